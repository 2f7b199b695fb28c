"""Seeded campaigns: plan, fly (companion.flight), aggregate the records into the results table
and figures, the fault envelope (`companion evaluate`). Reading one log is companion.analysis."""
