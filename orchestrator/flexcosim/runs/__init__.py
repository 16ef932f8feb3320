"""Runs as data and their execution: the machinery of step-size studies, sweeps and maps.

A *run* is one co-simulation of an SSP system, fully described by a RunSpec (archive content
hash, coupling algorithm, step, stop time, overridden parameters, analysis settings, and which
components play the plant, controller and reference). The modules, bottom up:

- setup: SetupError (one line for the command line) and Roles (by default the components
  named plant/controller/reference, else the one whose FMU declares the role's signals);
- records: RunRecord and RunOutcome, a finished run as the store keeps it and a batch
  passes it on (below both run and store, so that neither imports the other);
- run: RunSpec (its ``key``, a hash of its identity, names it) and execute_run (one spec in
  this process, measured; a failed run is a record, never an exception);
- store: RunStore, the finished runs on disk, resumable (``runs.jsonl``, ``runs/<key>.npz``),
  and content_digest, the identity of an archive;
- batch: execute, the specs a store lacks on an executor (executor: local processes or Dask,
  whose workers never import the caller's ``__main__``); a batch whose every run died in
  its worker raises;
- tables: write_table and write_json, the result tables;
- checks, limits: the checks before anything runs (options, output folder, limits);
- interruption, progress: SIGINT/SIGTERM as a flag, and the progress line of long batches.

A run is **bounded** when it reaches the stop time with every FMU call returning fmi2OK and
every recorded value finite, and max |theta - r| after the transient window stays below the
bound (docs/cosimulation.md).
"""
