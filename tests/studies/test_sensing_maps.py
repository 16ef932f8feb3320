"""Robustness maps over the SensorModel's axes (docs/robustness.md#sensing-axes)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.figures.sweep_curves import curve_groups


def test_law_2_is_bounded_behind_a_torque_lag_of_a_few_ms_only(built: Path, tmp_path: Path) -> None:
    """The chattering-free law's bounded band over the actuator's lag ends between 3 and 5 ms
    (measured 3.9 ms) under Gauss-Seidel, 20 s, the default verdict."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc-sensed.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    out = tmp_path / "map"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "robustness", str(archive),
                           "--axis", "sensor.torque_time_constant=0:0.1:5", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(out / "boundaries.csv", newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert row["nominal_bounded"] == "True" and row["lower"] == "0.0"
    assert 3e-3 <= float(row["upper"]) <= 5e-3


def _run_verdict(archive: Path, delay: int, stop_time: float, out: Path) -> bool:
    """Whether ``flexcosim run`` at one delay stays bounded by the map's verdict, judged here
    from its CSV: every value finite and max |theta - r| over the last quarter <= 1 rad
    (docs/robustness.md#verdicts)."""
    output = out / f"delay-{delay}.csv"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive), "--set",
                           f"sensor.delay_samples={delay}", "--stop-time", str(stop_time),
                           "--output", str(output)], capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        return False
    data = np.genfromtxt(output, delimiter=",", names=True)
    window = data["time"] >= 0.75 * stop_time
    error = data["planttheta"][window] - data["referencer"][window]
    return bool(data["time"][-1] >= stop_time - 1e-9 and np.all(np.isfinite(error))
                and np.max(np.abs(error)) <= 1.0)


def test_an_integer_delay_axis_ends_between_adjacent_integers(built: Path, tmp_path: Path) -> None:
    """Law 2, 10 s: the map over the Integer ``delay_samples`` runs integers only and ends its
    bounded band between two adjacent integers (4 and 5 samples, as over 20 s), whose
    verdicts two single runs confirm (docs/robustness.md#integer-axes)."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc-sensed.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    out = tmp_path / "map"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "robustness", str(archive),
                           "--axis", "sensor.delay_samples=0:10", "--stop-time", "10",
                           "--out", str(out), "--no-plots"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(out / "robustness.csv", newline="") as handle:
        values = [float(r["value"]) for r in csv.DictReader(handle)]
    assert values and all(v.is_integer() and 0 <= v <= 10 for v in values)
    with open(out / "boundaries.csv", newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert row["nominal_bounded"] == "True" and row["lower"] == "0.0" and row["lower_diverged"] == ""
    bounded, diverged = float(row["upper_bounded"]), float(row["upper_diverged"])
    assert diverged == bounded + 1 and float(row["upper"]) == bounded
    assert bounded == 4.0  # docs/robustness.md#sensing-axes: law 2 bounded to 4 ms of delay
    assert _run_verdict(archive, int(bounded), 10.0, tmp_path) is True
    assert _run_verdict(archive, int(diverged), 10.0, tmp_path) is False


def test_a_non_integer_end_of_an_integer_axis_is_refused_in_one_line(built: Path,
                                                                      tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "flexcosim", "robustness",
                           str(built / "ssp" / "example1-cf-atsmc-sensed.ssp"), "--axis",
                           "sensor.delay_samples=0:4.5", "--out", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert ("sensor.delay_samples is Integer in the FMU, so LOW and HIGH must be integers "
            "(got 0:4.5)") in done.stderr
    assert not (tmp_path / "x" / "runs.jsonl").exists()


def test_the_observer_bandwidth_trades_tracking_for_noise(built: Path, tmp_path: Path) -> None:
    """Law 4, 20 s: with an exact measurement the faster observer (400 rad/s) tracks better
    than the slower one (50 rad/s); with 1e-3 rad of noise it makes the control vary more than
    100 x faster (measured 4520 against 16 N.m/s; docs/robustness.md#the-observers-noise-trade-off)."""
    archive = built / "ssp" / "native" / "example1-ladrc-sensed.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    out = tmp_path / "sweep"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "sweep", str(archive), "--vary",
                           "controller.delta=0.0025,0.02", "--vary", "sensor.noise_std=0,0.001",
                           "--grid", "2", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(out / "results.csv", newline="") as handle:
        rows = {(r["controller.delta"], r["sensor.noise_std"]): r for r in csv.DictReader(handle)}
    rms = {key: float(r["rms_error"]) for key, r in rows.items()}
    variation = {key: float(r["total_variation_rate"]) for key, r in rows.items()}
    assert rms[("0.0025", "0")] < rms[("0.02", "0")]
    assert variation[("0.0025", "0.001")] > 100 * variation[("0.02", "0.001")]
    curves = out / "sweep-curves.png"  # the trade-off curves: a grid over two parameters
    assert curves.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_only_a_grid_of_a_few_lines_gets_curves() -> None:
    """Curves need 2 to MAX_LINES values of the line parameter; a line needs two converged
    points or more along the other; a random sample has a value per run and gets none."""
    grid = [{"a": a, "b": b, "status": "ok"} for a in (1.0, 2.0) for b in (0.0, 0.1, 0.2)]
    groups = curve_groups(grid, "a", "b")
    assert groups is not None and [[r["b"] for r in rows] for rows in groups.values()] == [
        [0.0, 0.1, 0.2], [0.0, 0.1, 0.2]]
    sample = [{"a": 0.1 * i, "b": 0.2 * i, "status": "ok"} for i in range(20)]
    assert curve_groups(sample, "a", "b") is None
    assert list(curve_groups(grid[:4], "a", "b")) == [1.0]  # a = 2 has one point only
    failed = [{**r, "status": "failed"} for r in grid]
    assert curve_groups(failed, "a", "b") is None


def test_law_2_loses_boundedness_to_a_measurement_delay_of_a_few_samples(built: Path,
                                                                         tmp_path: Path) -> None:
    """Example 1, law 2, 20 s: bounded with 2 samples (2 ms) of delay, diverged with 5."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc-sensed.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    out = tmp_path / "sweep"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "sweep", str(archive), "--vary",
                           "sensor.delay_samples=2,5", "--grid", "2", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(out / "results.csv", newline="") as handle:
        bounded = {r["sensor.delay_samples"]: r["bounded"] for r in csv.DictReader(handle)}
    assert bounded == {"2": "True", "5": "False"}


def test_law_1_on_the_rig_is_bounded_to_9_samples_of_delay(built: Path, tmp_path: Path) -> None:
    """The rig preset, law 1, Gauss-Seidel, 20 s: max |e| over 15-20 s crosses the 1 rad bound
    between 9 and 10 samples of delay (docs/robustness.md#sensing-axes, the rig's table)."""
    archive = built / "ssp" / "native" / "rig-atsmc.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    out = tmp_path / "map"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "robustness", str(archive),
                           "--axis", "sensor.delay_samples=0:20", "--out", str(out), "--no-plots"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    with open(out / "boundaries.csv", newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert (row["upper_bounded"], row["upper_diverged"], row["islands"]) == ("9.0", "10.0", "0")
