"""Reading flight logs: flight metrics, the results table and the text review of one log, the
review plots and the take-off metrics. Reads logs only; flying campaigns is companion.evaluation."""
from .metrics import flight_metrics
from .review import results_table, review

__all__ = ["flight_metrics", "results_table", "review"]
