"""Parallel speed-up of a step-size study: the same 16-run study with 1 and with 2 workers.

The study: Example 1 with the chattering-free law (``example1-cf-atsmc.ssp``), 10 s, Jacobi
and Gauss-Seidel at 8 macro steps from 1 ms to 10 ms. The reference step is set to the smallest
step, so the reference is the Gauss-Seidel 1 ms grid run itself and the study has exactly 16
runs. Each measurement is a whole ``run_study`` into a fresh output folder (nothing reused):
planning, the local process pool (``spawn``: its start-up is part of the cost), the runs,
storing each one, and the analysis. Rounds alternate 1 and 2 workers; the table shows medians.

Speed-up = wall(1 worker) / wall(2 workers); parallel efficiency = speed-up / 2. The ceiling is
set by the longest run (the 1 ms runs) and by the pool start-up, not by the parent, which
only collects results. The results of both variants are checked to be identical.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path

ARCHIVE = "example1-cf-atsmc.ssp"
STEPS = [1e-3, 1.25e-3, 2e-3, 2.5e-3, 4e-3, 5e-3, 8e-3, 1e-2]
STOP = 10.0
WORKERS = (1, 2)


def _study(build: Path, workers: int, out: Path) -> tuple[float, dict]:
    from flexcosim.runs.executor import LocalExecutor
    from flexcosim.studies.step_size import StudyConfig, run_study

    config = StudyConfig(build / "ssp" / ARCHIVE, STEPS, ["jacobi", "gauss-seidel"],
                         stop_time=STOP, reference_step=STEPS[0])
    start = time.perf_counter()
    with LocalExecutor(workers) as executor:
        result = run_study(config, out=out, executor=executor)
    wall = time.perf_counter() - start
    if result.executed != 16:
        raise RuntimeError(f"expected 16 runs, executed {result.executed}")
    data = result.to_json()
    for row in data["runs"] + data["references"]:
        row.pop("wall_time")
    serial = sum(r["wall_time"] for r in result.runs if r["wall_time"] == r["wall_time"])
    return wall, {"runs": data["runs"], "serial_run_time": serial}


def run(build: Path, rounds: int = 3) -> dict:
    """Median wall time of the study per worker count, speed-up and parallel efficiency."""
    walls: dict[int, list[float]] = {w: [] for w in WORKERS}
    run_seconds: dict[int, list[float]] = {w: [] for w in WORKERS}
    outputs: dict[int, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for round_index in range(rounds):
            for workers in WORKERS:
                wall, data = _study(build, workers, Path(tmp) / f"r{round_index}-w{workers}")
                walls[workers].append(wall)
                run_seconds[workers].append(data["serial_run_time"])
                outputs[workers] = json.dumps(data["runs"], sort_keys=True)
    median = {w: statistics.median(v) for w, v in walls.items()}
    speedup = median[1] / median[2]
    return {
        "system": ARCHIVE, "stop_time": STOP, "steps": STEPS, "runs": 16,
        "cores": os.cpu_count(), "rounds": rounds,
        "wall_s": {str(w): median[w] for w in WORKERS},
        "wall_samples_s": {str(w): walls[w] for w in WORKERS},
        "sum_of_run_wall_s": {str(w): statistics.median(run_seconds[w]) for w in WORKERS},
        "speedup": speedup, "efficiency": speedup / 2,
        "identical_results": outputs[1] == outputs[2],
    }


def report(result: dict) -> str:
    wall, runs = result["wall_s"], result["sum_of_run_wall_s"]
    lines = [
        f"| 16-run study ({result['system']}, {result['stop_time']:g} s, Jacobi + Gauss-Seidel "
        "x 8 steps 1-10 ms) | wall [s] | sum of run wall times [s] |",
        "|---|---|---|",
        f"| 1 worker | {wall['1']:.2f} | {runs['1']:.2f} |",
        f"| 2 workers | {wall['2']:.2f} | {runs['2']:.2f} |",
        "",
        f"speed-up {result['speedup']:.2f}, parallel efficiency {100 * result['efficiency']:.0f} % "
        f"({result['cores']} cores, median of {result['rounds']} alternating rounds); results "
        f"identical: {'yes' if result['identical_results'] else 'NO'}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    outcome = run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build"))
    print(report(outcome))
