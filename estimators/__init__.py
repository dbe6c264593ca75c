"""Onboard (estimators) side of the companion computer; see the estimator and controller issues."""
