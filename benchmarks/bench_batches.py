"""Runs per second of native batches: a 100-run sweep of Example 1's native archive (Monte
Carlo over the tip payload, 20 s runs at 1 ms) with 1 and 2 workers, and the robustness maps of
`flexcosim paper --example 1 --robustness --native` (250 runs), each a whole command into a
fresh output folder (interpreter and pool start-up included).

    python benchmarks/run_benchmarks.py --build build --only batches

The stepping time of the paper's maps is the sum of the runs' own wall times (the
``wall_time`` of each record in runs.jsonl: set-up, stepping and measuring of each run);
the ratio command / stepping is the goal's measure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _timed(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, cwd=REPO, capture_output=True)
    return time.perf_counter() - t0


def _run_walls(folder: Path) -> float:
    total = 0.0
    for journal in folder.rglob("runs.jsonl"):
        for line in journal.read_text().splitlines():
            total += json.loads(line).get("record", json.loads(line)).get("wall_time") or 0.0
    return total


def run(build: Path) -> dict:
    cli = [sys.executable, "-m", "flexcosim"]
    native = build / "ssp" / "native" / "example1-cf-atsmc.ssp"
    result: dict = {"sweep_runs_per_s": {}, "load": []}
    with tempfile.TemporaryDirectory(prefix="bench-batches-") as tmp:
        for workers in (1, 2):
            out = Path(tmp) / f"sweep{workers}"
            seconds = _timed([*cli, "sweep", str(native), "--vary", "plant.m_tip=0:0.2",
                              "--samples", "100", "--stop-time", "20", "--workers",
                              str(workers), "--out", str(out), "--no-plots"])
            result["sweep_runs_per_s"][str(workers)] = 100 / seconds
            result["load"].append(os.getloadavg()[0])
        out = Path(tmp) / "paper"
        seconds = _timed([*cli, "paper", "--example", "1", "--robustness", "--native",
                          "--build", str(build), "--out", str(out)])
        result["paper_robustness_s"] = seconds
        result["paper_runs_wall_s"] = _run_walls(out)
        result["load"].append(os.getloadavg()[0])
    return result


def report(result: dict) -> str:
    sweep, runs = result["sweep_runs_per_s"], result["paper_runs_wall_s"]
    lines = ["| batch | value |", "|---|---|",
             f"| 100-run native sweep, 1 worker (runs/s) | {sweep['1']:.1f} |",
             f"| the same, 2 workers (runs/s) | {sweep['2']:.1f} |",
             f"| `flexcosim paper --example 1 --robustness --native`, whole command (s) | "
             f"{result['paper_robustness_s']:.1f} |",
             f"| the runs' own wall times, summed (s) | {result['paper_runs_wall_s']:.1f} |",
             f"| command / runs | {result['paper_robustness_s'] / max(runs, 1e-9):.2f} |",
             f"\nload averages (1 min) after each: {', '.join(f'{x:.1f}' for x in result['load'])}"]
    return "\n".join(lines)
