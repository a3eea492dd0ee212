"""Runners: one run, a sweep of runs, the trade-off study, and their progress display."""
