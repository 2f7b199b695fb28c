"""The companion's flight log: MCAP writer (a writer process), protobuf schemas, reader (docs/flightlog.md)."""
from .reader import FlightLog, open_log
from .writer import FlightLogError, FlightLogWriter, log_path, run_metadata

__all__ = ["FlightLogWriter", "FlightLogError", "FlightLog", "log_path", "open_log",
           "run_metadata"]
