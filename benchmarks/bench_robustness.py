"""Runs per second of a robustness map (``flexcosim robustness``) with 1 and with 2 workers.

The map: Example 1's ATSMC and chattering-free ATSMC (``example1-atsmc.ssp``,
``example1-cf-atsmc.ssp``), 20 s runs, the tip payload over 0-0.2 kg (5 points) and the macro
step over 1-50 ms (3 points), boundaries bisected to 10 % of each axis: a grid batch then
bisection rounds, each round one batch of every open boundary. Each measurement is a whole
``run_robustness`` into a fresh output folder (nothing reused), the local pool's ``spawn``
start-up included. Rounds alternate 1 and 2 workers; the table shows medians.

Parallel efficiency = (runs/s with 2 workers) / (2 x runs/s with 1 worker). Bisection rounds
hold few runs (one per open boundary), so the pool idles at the end of each round: the
efficiency is lower than a flat study's. The results of both variants are checked identical.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path

ARCHIVES = ("example1-atsmc.ssp", "example1-cf-atsmc.ssp")
PAYLOAD = "plant.m_tip=0:0.2:5"
STEPS = [1e-3, 1e-2, 5e-2]
STOP = 20.0
RESOLUTION = 0.1
WORKERS = (1, 2)


def _map(build: Path, workers: int, out: Path) -> tuple[float, int, str]:
    from flexcosim.runs.executor import LocalExecutor
    from flexcosim.studies.robustness import RobustnessConfig, parse_axis, run_robustness, step_axis

    config = RobustnessConfig([build / "ssp" / name for name in ARCHIVES],
                              [parse_axis(PAYLOAD), step_axis(STEPS)], stop_time=STOP,
                              resolution=RESOLUTION)
    start = time.perf_counter()
    with LocalExecutor(workers) as executor:
        result = run_robustness(config, out=out, executor=executor)
    wall = time.perf_counter() - start
    rows = [{k: v for k, v in row.items() if k != "wall_time"} for row in result.to_json()["runs"]]
    return wall, result.executed, json.dumps(rows, sort_keys=True)


def run(build: Path, rounds: int = 3) -> dict:
    """Median runs per second per worker count and the parallel efficiency."""
    walls: dict[int, list[float]] = {w: [] for w in WORKERS}
    executed: dict[int, int] = {}
    outputs: dict[int, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for round_index in range(rounds):
            for workers in WORKERS:
                wall, count, rows = _map(build, workers, Path(tmp) / f"r{round_index}-w{workers}")
                walls[workers].append(wall)
                executed[workers], outputs[workers] = count, rows
    rate = {w: executed[w] / statistics.median(walls[w]) for w in WORKERS}
    return {
        "archives": list(ARCHIVES), "axes": [PAYLOAD, f"steps {STEPS}"], "stop_time": STOP,
        "resolution": RESOLUTION, "runs": executed[1], "cores": os.cpu_count(), "rounds": rounds,
        "wall_s": {str(w): statistics.median(walls[w]) for w in WORKERS},
        "wall_samples_s": {str(w): walls[w] for w in WORKERS},
        "runs_per_s": {str(w): rate[w] for w in WORKERS},
        "efficiency": rate[2] / (2 * rate[1]),
        "identical_results": outputs[1] == outputs[2],
    }


def report(result: dict) -> str:
    wall, rate = result["wall_s"], result["runs_per_s"]
    lines = [
        f"| robustness map ({result['runs']} runs of {result['stop_time']:g} s: 2 archives x "
        "payload and step axes, bisected) | wall [s] | runs/s |",
        "|---|---|---|",
        f"| 1 worker | {wall['1']:.2f} | {rate['1']:.2f} |",
        f"| 2 workers | {wall['2']:.2f} | {rate['2']:.2f} |",
        "",
        f"parallel efficiency {100 * result['efficiency']:.0f} % ({result['cores']} cores, median "
        f"of {result['rounds']} alternating rounds); results identical: "
        f"{'yes' if result['identical_results'] else 'NO'}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    outcome = run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build"))
    print(report(outcome))
