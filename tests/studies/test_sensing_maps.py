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
