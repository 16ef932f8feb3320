"""Reference trajectories: the pure module against calculus, the FMU against the pure module."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
import reference_trajectories as traj


@pytest.mark.parametrize("shape", [1, 2, 3, 4])
def test_derivatives_are_consistent(shape: int) -> None:
    """r' and r'' equal central differences of r and r' (h = 1e-6: agreement to ~1e-8)."""
    p = {**traj.DEFAULT_PARAMETERS, "shape": shape, "amplitude": 0.8, "omega": 2.0,
         "phase": 0.3, "offset": 0.1, "t_start": 0.5, "duration": 1.5, "dwell": 0.7}
    h = 1e-6
    for k in range(1, 160):
        t = 0.05 * k + 0.0123
        r_p, dr_p, _ = traj.reference(t + h, p)
        r_m, dr_m, _ = traj.reference(t - h, p)
        _, dr, ddr = traj.reference(t, p)
        assert dr == pytest.approx((r_p - r_m) / (2 * h), abs=1e-7)
        assert ddr == pytest.approx((dr_p - dr_m) / (2 * h), abs=1e-6)


def test_move_is_rest_to_rest() -> None:
    p = {**traj.DEFAULT_PARAMETERS, "shape": 2, "amplitude": 1.2, "t_start": 1.0, "duration": 2.0}
    assert traj.reference(0.5, p) == (0.0, 0.0, 0.0)
    assert traj.reference(3.5, p) == (1.2, 0.0, 0.0)
    assert traj.reference(2.0, p)[0] == pytest.approx(0.6, abs=1e-15)  # midpoint by symmetry
    for t in (1.0, 3.0):  # continuity of r, r', r'' at both ends
        before, after = traj.reference(t - 1e-9, p), traj.reference(t + 1e-9, p)
        assert before == pytest.approx(after, abs=1e-6)


def test_pick_and_place_moves_back_and_forth_and_rests() -> None:
    """Shape 4: at rest at offset until t_start, then each cycle of duration + dwell is a
    quintic move (the move of shape 2, from where the last one ended) and a rest; r, r', r''
    are continuous at every start and end of a move."""
    p = {**traj.DEFAULT_PARAMETERS, "shape": 4, "amplitude": 1.2, "offset": 0.3, "t_start": 1.0,
         "duration": 0.4, "dwell": 1.5}
    move = {**p, "shape": 2}
    assert traj.reference(0.7, p) == (0.3, 0.0, 0.0)
    for k, (low, high) in enumerate([(0.3, 1.5), (1.5, 0.3), (0.3, 1.5)]):
        start = 1.0 + 1.9 * k
        for into in (0.05, 0.2, 0.33):  # during the move: shape 2's move, mirrored when back
            r, dr, ddr = traj.reference(start + into, p)
            r2, dr2, ddr2 = traj.reference(1.0 + into, move)
            sign = 1.0 if k % 2 == 0 else -1.0
            assert r == pytest.approx(low + sign * (r2 - 0.3), abs=1e-12)
            assert (dr, ddr) == pytest.approx((sign * dr2, sign * ddr2), abs=1e-9)
        for into in (0.41, 1.0, 1.89):  # resting at the move's end
            assert traj.reference(start + into, p) == pytest.approx((high, 0.0, 0.0), abs=1e-12)
        for t in (start, start + 0.4):  # continuity at both ends (r'' moves 1e-6 in 2e-9 s)
            before, after = traj.reference(t - 1e-9, p), traj.reference(t + 1e-9, p)
            assert before == pytest.approx(after, abs=1e-5)


def test_fmu_is_the_paper_reference_by_default(built: Path, tmp_path: Path) -> None:
    """`fmpy simulate` of ReferenceGenerator.fmu as it is gives r = sin t, r' = cos t,
    r'' = -sin t at every communication point (exactly: the same math.sin)."""
    out = tmp_path / "ref.csv"
    subprocess.run([sys.executable, "-m", "fmpy", "simulate",
                    str(built / "fmus" / "ReferenceGenerator.fmu"), "--stop-time", "5",
                    "--output-interval", "0.01", "--output-file", str(out)],
                   check=True, capture_output=True)
    with open(out) as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 501
    for row in rows:
        t = float(row["time"])
        assert float(row["r"]) == pytest.approx(math.sin(t), abs=1e-12)
        assert float(row["dr"]) == pytest.approx(math.cos(t), abs=1e-12)
        assert float(row["ddr"]) == pytest.approx(-math.sin(t), abs=1e-12)
