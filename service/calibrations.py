"""Calibrations and predictions in the service (issue 12 §2-3): parents of child simulations, one round of children at a time."""
