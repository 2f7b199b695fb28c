"""The flight log's end event: how the companion records why a flight ended, and which reasons
are a flight flown to its end. Written by the loop (companion/loop.py), read by the log metrics
(companion/analysis/metrics.py)."""

# The companion logs why a flight ended as an event "flight end: REASON";
# only the NORMAL_ENDS reasons are a flight flown to its end.
END_EVENT_PREFIX = "flight end: "
PILOT_END = "disarmed after the pilot's flight"   # flight.autonomous off: how a pilot's flight ends
NORMAL_ENDS = ("mission complete", "duration reached", PILOT_END)
