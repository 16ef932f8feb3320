"""Default limits of a batch and of one run (the options --max-runs and --max-steps raise
them), in a module of their own so that the command line reads them without importing the
batch machinery (a faster start of ``flexcosim run``)."""

#: Default limits of one study, sweep or map.
MAX_RUNS = 10_000
MAX_STEPS = 1e9  # macro steps over all runs (about a day of pythonfmu FMUs on one core)
#: Default limit of base steps of one `flexcosim run` (its --max-steps raises it).
MAX_RUN_STEPS = 1e8
