"""Experiments built on runs: step-size studies, sweeps, robustness maps."""
