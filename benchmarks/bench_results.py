"""Result writing and the whole `flexcosim run`: the compiled CSV writer against the Python
one (same bytes), the end-to-end run of Example 1's native archive against the Python loop
on the pythonfmu archive, and the peak memory (RSS) of runs of 2e5 and 2e6 rows.

    python benchmarks/run_benchmarks.py --build build --only results

End-to-end times are of the whole command, `flexcosim run ARCHIVE --algorithm jacobi --output
o.csv` (20 s at 1 ms, 20,001 rows of 21 columns), interleaved round by round; the stepping
time is run(20 s) - run(1 ms) of the same command. Peak RSS is the child's ru_maxrss.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROUNDS = 3
REPO = Path(__file__).resolve().parents[1]


def _writers() -> dict[str, float]:
    """Seconds to format 20,001 rows of 21 columns of CSV, compiled and Python, median of 3."""
    from orchestrator.core import format_csv_rows
    from orchestrator.results import python_csv_rows

    rows = np.random.default_rng(1).standard_normal((20_001, 21))
    raw = memoryview(rows).cast("B")
    assert format_csv_rows(raw, 20_001, 21) == python_csv_rows(raw, 20_001, 21)
    times: dict[str, list[float]] = {"compiled": [], "python": []}
    for _ in range(ROUNDS):
        for name, fmt in (("compiled", format_csv_rows), ("python", python_csv_rows)):
            t0 = time.perf_counter()
            fmt(raw, 20_001, 21)
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(values) for name, values in times.items()}


def _command(archive: Path, stop: str, output: Path, *extra: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(archive), "--algorithm",
                    "jacobi", "--stop-time", stop, "--output", str(output), *extra], check=True,
                   cwd=REPO, capture_output=True)
    return time.perf_counter() - t0


def _end_to_end(build: Path, folder: Path) -> dict[str, dict[str, float]]:
    variants = {"native, compiled core": (build / "ssp" / "native" / "example1-cf-atsmc.ssp", ()),
                "pythonfmu, Python loop": (build / "ssp" / "example1-cf-atsmc.ssp",
                                           ("--core", "python"))}
    samples = {name: {"20": [], "0.001": []} for name in variants}
    for archive, extra in variants.values():  # warm the caches
        _command(archive, "0.001", folder / "warm.csv", *extra)
    for _ in range(ROUNDS):
        for name, (archive, extra) in variants.items():
            for stop in ("20", "0.001"):
                samples[name][stop].append(_command(archive, stop, folder / "o.csv", *extra))
    return {name: {"total": statistics.median(s["20"]), "start": statistics.median(s["0.001"])}
            for name, s in samples.items()}


def _peak_rss(archive: Path, stop: str, output: Path) -> float:
    """MB of peak RSS of one `flexcosim run` child (ru_maxrss of the children, alone)."""
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
            "capture_output=True); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    done = subprocess.run([sys.executable, "-c", code, sys.executable, "-m", "orchestrator.cli",
                           "run", str(archive), "--stop-time", stop, "--output", str(output)],
                          check=True, cwd=REPO, capture_output=True, text=True)
    return int(done.stdout.strip()) / 1024


def run(build: Path) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-results-") as tmp:
        folder = Path(tmp)
        native = build / "ssp" / "native" / "example1-cf-atsmc.ssp"
        rss = {rows: _peak_rss(native, str(rows / 1000), folder / "big.csv")
               for rows in (200_000, 2_000_000)}
        return {"writers_s": _writers(), "end_to_end_s": _end_to_end(build, folder),
                "peak_rss_mb": {str(k): v for k, v in rss.items()},
                "rusage_self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "load": os.getloadavg()}


def report(result: dict) -> str:
    w = result["writers_s"]
    e = result["end_to_end_s"]
    native, python = e["native, compiled core"], e["pythonfmu, Python loop"]
    lines = ["| measure | value |", "|---|---|",
             f"| CSV text of 20,001 x 21 values, Python writer (s) | {w['python']:.3f} |",
             f"| the same, compiled writer (s) | {w['compiled']:.4f} |",
             f"| Python / compiled writer | {w['python'] / w['compiled']:.1f} |"]
    for name, value in e.items():
        lines.append(f"| `flexcosim run` {name}: 20 s run / 1 ms run (s) | "
                     f"{value['total']:.2f} / {value['start']:.2f} |")
    lines.append(f"| end to end, Python loop on pythonfmu / native compiled | "
                 f"{python['total'] / native['total']:.1f} |")
    lines.append(f"| stepping+recording (20 s - 1 ms runs), same ratio | "
                 f"{(python['total'] - python['start']) / (native['total'] - native['start']):.1f} |")
    for rows, mb in result["peak_rss_mb"].items():
        lines.append(f"| peak RSS of `flexcosim run` writing {int(rows):,} rows (MB) | {mb:.0f} |")
    lines.append(f"| load average during the run | {result['load'][0]:.1f} |")
    return "\n".join(lines)
