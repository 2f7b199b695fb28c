"""Log evaluation: flight metrics, the results table and the text review of one log."""
from .metrics import flight_metrics
from .review import results_table, review

__all__ = ["flight_metrics", "results_table", "review"]
