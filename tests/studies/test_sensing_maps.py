"""Robustness maps over the SensorModel's axes (docs/robustness.md#sensing-axes)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest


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


def test_an_integer_sensor_axis_is_refused_in_one_line(built: Path, tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "flexcosim", "robustness",
                           str(built / "ssp" / "example1-cf-atsmc-sensed.ssp"), "--axis",
                           "sensor.delay_samples=0:4", "--out", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "sensor.delay_samples is Integer in the FMU" in done.stderr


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
