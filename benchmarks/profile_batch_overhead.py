"""Where a batch's time goes beyond its runs' own stepping: a profile of ``execute_run``.

A robustness map spends, per run, the archive's reading (``spec_system``), the master's
set-up and stepping (``Master.run``, whose wall time the record keeps) and the measures of
the record (``_measure``: control metrics, the recorded rows as an array). This runs
``RUNS`` of the map's runs (Example 1, law 2, native archive, 20 s, steps of 1 and 10 ms,
five tip payloads, twice each) one after another in this process, after one warm-up run,
under cProfile, and prints the ratio of the whole to the sum of the runs' ``Master.run``
wall times (the maps' goal: at most 1.6), then the functions by cumulative time.

Usage: python benchmarks/profile_batch_overhead.py [--build build] [--top 35]
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import pstats
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent / "orchestrator")]

ARCHIVE = "example1-cf-atsmc.ssp"
STEPS = (1e-3, 1e-2)
PAYLOADS = (0.0, 0.05, 0.1, 0.15, 0.2)
STOP = 20.0


def specs(archive: Path) -> list:
    """The runs: each step and payload, twice (RunSpec as the maps make them)."""
    from flexcosim.runs.run import RunSpec

    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    return [RunSpec(str(archive), digest, "gauss-seidel", step, STOP, 5.0, 1.0,
                    parameters=(("plant.m_tip", payload),))
            for step in STEPS for payload in PAYLOADS] * 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--top", type=int, default=35)
    args = parser.parse_args(argv)
    from flexcosim.runs.run import execute_run

    runs = specs(Path(args.build) / "ssp" / "native" / ARCHIVE)
    execute_run(runs[0])  # the imports and the FMU cache, as a worker's first run
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    walls = [execute_run(spec)["record"]["wall_time"] for spec in runs]
    profile.disable()
    total = time.perf_counter() - start
    print(f"{len(runs)} runs: {total:.2f} s in all, {sum(walls):.2f} s in Master.run, "
          f"ratio {total / sum(walls):.2f}")
    pstats.Stats(profile).sort_stats("cumulative").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
