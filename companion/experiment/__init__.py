"""The paper's experiment, part one: the data-collection set (plan.py) and flying it (collect.py)."""
