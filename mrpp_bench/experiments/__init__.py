"""Experiment runner, sweeps and reports."""
