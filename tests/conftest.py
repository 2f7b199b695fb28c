"""Suite-wide test settings."""
from hypothesis import settings

# The suite shares 2 cores with the separate plant/companion processes of the end-to-end tests:
# Hypothesis's per-example deadline (200 ms) then fails pure-logic property tests at random.
# Speed is measured in bench/, never asserted here, so no test has a deadline.
# derandomize: the same examples on every run, so a CI result is reproducible (issue 12).
settings.register_profile("suite", deadline=None, derandomize=True)
settings.load_profile("suite")
