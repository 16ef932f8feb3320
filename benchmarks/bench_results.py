"""Result writing and the whole `flexcosim run`: the compiled CSV writer against the Python
one and release 0.1.0's loop (same bytes); the end-to-end run of Example 1's native archive
(20 s at 1 ms, Jacobi, 20,001 rows of 21 columns to CSV) against the Python loop on the
pythonfmu archive, libcosim on the native archive with its file observer (every variable of
every component to CSV at every step) and FMPy's simulate_fmu + write_csv on the native plant
alone; the peak memory (RSS) of runs of 2e5 and 2e6 rows.

    python benchmarks/run_benchmarks.py --build build --only results

Each end-to-end variant is a whole command (interpreter start included), run for 20 s and for
1 ms, interleaved round by round; 20 s - 1 ms is its stepping and recording, the 1 ms run its
start (to the first step) and end. Two floors are timed the same way: the interpreter alone,
and the import of numpy and FMPy that every run needed before the fast start. Peak RSS is the
child's ru_maxrss.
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


def _todays_writer(columns: list[np.ndarray]) -> str:
    """The CSV loop of release 0.1.0 (repr of each value, column by column), for the ratio."""
    return "".join(",".join(repr(float(column[i])) for column in columns) + "\n"
                   for i in range(len(columns[0])))


def _writers() -> dict[str, float]:
    """Seconds to format 20,001 rows of 21 columns of CSV: compiled, the Python writer, and
    release 0.1.0's loop; median of 3."""
    from flexcosim.master.compiled_core import format_csv_rows
    from flexcosim.master.result_files import python_csv_rows

    rows = np.random.default_rng(1).standard_normal((20_001, 21))
    raw = memoryview(rows).cast("B")
    assert format_csv_rows(raw, 20_001, 21) == python_csv_rows(raw, 20_001, 21)
    columns = [rows[:, j].copy() for j in range(21)]
    variants = {"compiled": lambda: format_csv_rows(raw, 20_001, 21),
                "python": lambda: python_csv_rows(raw, 20_001, 21),
                "0.1.0": lambda: _todays_writer(columns)}
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(ROUNDS):
        for name, variant in variants.items():
            t0 = time.perf_counter()
            variant()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(values) for name, values in times.items()}


LIBCOSIM = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.WARNING)
execution = CosimExecution.from_ssp_file(sys.argv[1])
execution.add_observer(CosimObserver.create_to_dir(sys.argv[3]))
assert execution.simulate_until(round(float(sys.argv[2]) * 1e9))
"""
FMPY = """
import sys
from fmpy import simulate_fmu
from fmpy.util import write_csv
result = simulate_fmu(sys.argv[1], stop_time=float(sys.argv[2]), step_size=1e-3,
                      output_interval=1e-3)
write_csv(sys.argv[3] + "/fmpy.csv", result)
"""


def _commands(build: Path, folder: Path) -> dict[str, object]:
    """The end-to-end variants: argv for a stop time, each writing every step to a file."""
    native = build / "ssp" / "native" / "example1-cf-atsmc.ssp"
    plant = build / "fmus" / "native" / "FlexibleLinkPlant.fmu"
    ours = [sys.executable, "-m", "flexcosim", "run", "--algorithm", "jacobi",
            "--output", str(folder / "o.csv")]
    return {
        "flexcosim run, native archive, compiled core": lambda stop: [*ours, str(native),
                                                                    "--stop-time", stop],
        "flexcosim run, pythonfmu archive, Python loop": lambda stop: [
            *ours, str(build / "ssp" / "example1-cf-atsmc.ssp"), "--stop-time", stop,
            "--core", "python"],
        "libcosim, native archive, file observer (CSV, all variables)": lambda stop: [
            sys.executable, "-c", LIBCOSIM, str(native), stop, str(folder / "libcosim")],
        "FMPy simulate_fmu + write_csv, native plant FMU alone": lambda stop: [
            sys.executable, "-c", FMPY, str(plant), stop, str(folder)],
        "floor: the interpreter alone (python -c pass)": lambda stop: [
            sys.executable, "-c", "pass"],
        "floor: importing numpy and FMPy (what a run imported before)": lambda stop: [
            sys.executable, "-c", "import numpy, fmpy"],
    }


def _child_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _end_to_end(build: Path, folder: Path) -> dict[str, dict[str, float]]:
    """Median wall and CPU seconds (user + system, the child's own) of each command for 20 s
    and for 1 ms, interleaved round by round."""
    (folder / "libcosim").mkdir(exist_ok=True)
    variants = _commands(build, folder)
    samples = {name: {"20": [], "0.001": [], "cpu20": [], "cpu0.001": []} for name in variants}
    for argv in variants.values():  # warm the caches
        subprocess.run(argv("0.001"), check=True, cwd=REPO, capture_output=True)
    for _ in range(ROUNDS):
        for name, argv in variants.items():
            for stop in ("20", "0.001"):
                cpu, t0 = _child_cpu(), time.perf_counter()
                subprocess.run(argv(stop), check=True, cwd=REPO, capture_output=True)
                samples[name][stop].append(time.perf_counter() - t0)
                samples[name]["cpu" + stop].append(_child_cpu() - cpu)
    return {name: {"total": statistics.median(s["20"]), "start": statistics.median(s["0.001"]),
                   "total_cpu": statistics.median(s["cpu20"]),
                   "start_cpu": statistics.median(s["cpu0.001"])}
            for name, s in samples.items()}


def _peak_rss(archive: Path, stop: str, output: Path) -> float:
    """MB of peak RSS of one `flexcosim run` child (ru_maxrss of the children, alone)."""
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
            "capture_output=True); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    done = subprocess.run([sys.executable, "-c", code, sys.executable, "-m", "flexcosim",
                           "run", str(archive), "--stop-time", stop, "--output", str(output)],
                          check=True, cwd=REPO, capture_output=True, text=True)
    return int(done.stdout.strip()) / 1024


def run(build: Path) -> dict:
    # the bytecode an installed package has (pip compiles it): without it every start compiles
    # the project's modules anew (as under PYTHONDONTWRITEBYTECODE=1)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(REPO / "orchestrator" / "flexcosim")],
                   check=True, capture_output=True)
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
    names = list(e)
    native = e[names[0]]
    lines = ["| CSV text of 20,001 rows x 21 values | s | / compiled |", "|---|---|---|"]
    for name, label in (("0.1.0", "release 0.1.0's loop (repr per value)"),
                        ("python", "the Python writer now (Python loop)"),
                        ("compiled", "the compiled writer (csv_format.c)")):
        lines.append(f"| {label} | {w[name]:.4f} | {w[name] / w['compiled']:.1f} |")
    lines += ["", "| end to end, 20 s at 1 ms, every step to a file | 20 s run, wall (s) | "
              "1 ms run, wall (s) | 20 s - 1 ms, wall (s) | 20 s run / ours, wall | "
              "20 s run, CPU (s) | 1 ms run, CPU (s) | 20 s run / ours, CPU |",
              "|---|---|---|---|---|---|---|---|"]
    for name in names:
        value = e[name]
        lines.append(f"| {name} | {value['total']:.3f} | {value['start']:.3f} | "
                     f"{value['total'] - value['start']:.3f} | "
                     f"{value['total'] / native['total']:.1f} | {value['total_cpu']:.3f} | "
                     f"{value['start_cpu']:.3f} | "
                     f"{value['total_cpu'] / native['total_cpu']:.1f} |")
    lines += ["", "| peak RSS of `flexcosim run` (native, CSV) | MB |", "|---|---|"]
    for rows, mb in result["peak_rss_mb"].items():
        lines.append(f"| {int(rows):,} rows | {mb:.0f} |")
    lines.append(f"\nload average (1 min) at the end: {result['load'][0]:.1f}")
    return "\n".join(lines)
