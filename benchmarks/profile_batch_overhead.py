"""Where a batch's time goes beyond its runs' own stepping: a profile of ``execute_run``.

A batch spends, per run, the archive's reading (``spec_system``), the master's set-up and
stepping (``Master.run``, whose wall time the record keeps) and the measures of the record.
This runs 20 of a map's runs (Example 1, law 2, native archive, 20 s, steps of 1 and 10 ms,
five tip payloads, twice each) one after another in this process, after one warm-up run,
under cProfile, and prints the ratio of the whole to the sum of the runs' ``Master.run``
wall times (the maps' goal: at most 1.6), then the functions by cumulative time.

``--task map`` (the default) runs them as a robustness map does
(flexcosim.studies.robustness.measure_point: every Real output recorded, the map's measures);
``--task run`` as studies and sweeps do (flexcosim.runs.run.execute_run: the recorded roles,
the control metrics of the record, ``_measure``). ``--no-profile`` times them without
cProfile (whose own cost falls on the many small calls outside the stepping).

Usage: python benchmarks/profile_batch_overhead.py [--build build] [--task map|run]
       [--top 35] [--no-profile]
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


def specs(archive: Path, transient: float = 5.0) -> list:
    """The runs: each step and payload, twice (RunSpec as the maps make them; a map's
    ``transient`` is the start of its final window)."""
    from flexcosim.runs.run import RunSpec

    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    return [RunSpec(str(archive), digest, "gauss-seidel", step, STOP, transient, 1.0,
                    parameters=(("plant.m_tip", payload),))
            for step in STEPS for payload in PAYLOADS] * 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--task", choices=("map", "run"), default="map")
    parser.add_argument("--top", type=int, default=35)
    parser.add_argument("--no-profile", action="store_true")
    args = parser.parse_args(argv)
    if args.task == "map":
        from flexcosim.studies.robustness import measure_point as task
    else:
        from flexcosim.runs.run import execute_run as task
    archive = Path(args.build) / "ssp" / "native" / ARCHIVE
    runs = specs(archive, STOP - 0.25 * STOP if args.task == "map" else 5.0)
    task(runs[0])  # the imports and the FMU cache, as a worker's first run
    profile = None if args.no_profile else cProfile.Profile()
    start = time.perf_counter()
    if profile is not None:
        profile.enable()
    walls = [task(spec)["record"]["wall_time"] for spec in runs]
    if profile is not None:
        profile.disable()
    total = time.perf_counter() - start
    print(f"{args.task}: {len(runs)} runs: {total:.3f} s in all, {sum(walls):.3f} s in "
          f"Master.run, ratio {total / sum(walls):.2f}")
    if profile is not None:
        pstats.Stats(profile).sort_stats("cumulative").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
