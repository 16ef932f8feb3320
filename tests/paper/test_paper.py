"""The paper's examples from the built archives: its claims, checked at a 1 ms step.

Both examples run for laws 1-4 once per test session (``flexcosim paper`` does the same).
Bounds: 5e-3 rad on the RMS tracking error over the last 15 s; what we measure
is printed in the README (about 2e-5 for law 1 and 9e-5 for law 2).
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.paper.examples import check_claims, run_example


@pytest.fixture(scope="module")
def examples(built: Path) -> dict:
    return {n: run_example(n, built) for n in (1, 2)}


@pytest.mark.slow
@pytest.mark.parametrize("example", [1, 2])
@pytest.mark.parametrize("law", [1, 2])
def test_laws_1_and_2_track_within_the_saturation(examples: dict, example: int, law: int) -> None:
    result = examples[example]
    run = next(r for r in result.runs if r.law == law)
    assert run.error is None
    data = run.data
    assert run.metrics.rms_error < 5e-3                      # the stated bound
    assert run.metrics.rms_error < 2e-4                      # measured: 2.0e-5 .. 8.7e-5
    applied = data["plant.tau_applied"]
    assert applied.min() >= result.tau_min and applied.max() <= result.tau_max
    # the observer error converges: over the last 15 s it is a fraction of the first 5 s
    # and of the disturbance itself (measured: 1.45 / 0.37 rad/s2 in Example 1, 0.14 / 0.05
    # in Example 2, against RMS Omega of 3-12 rad/s2)
    late = data["time"] >= 5.0
    error = data["controller.Omega_hat"] - data["plant.Omega"]
    rms_late = np.sqrt(np.mean(error[late] ** 2))
    rms_early = np.sqrt(np.mean(error[~late] ** 2))
    rms_omega = np.sqrt(np.mean(data["plant.Omega"][late] ** 2))
    assert rms_late < rms_early
    assert rms_late < 0.25 * rms_omega


#: What the paper claims and what we measure on our plant (README "The paper's claims").
EXPECTED_CLAIMS = {
    1: [False, False, False, False],
    2: [False, False, False, True],
}


@pytest.mark.parametrize("example", [1, 2])
def test_claims_as_reported_in_the_readme(examples: dict, example: int) -> None:
    """The status of each claim is what the README reports; if a change flips one, the README
    must be updated with it (the evidence strings give the numbers)."""
    claims = check_claims(examples[example])
    assert [c.holds for c in claims] == EXPECTED_CLAIMS[example], [
        (c.claim, c.holds, c.evidence) for c in claims]


@pytest.mark.slow
def test_paper_command_writes_figures_and_tables(built: Path, tmp_path: Path) -> None:
    out = tmp_path / "example1"
    result = subprocess.run(
        [sys.executable, "-m", "flexcosim", "paper", "--example", "1", "--build", str(built),
         "--out", str(out), "--stop-time", "2"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    names = {p.name for p in out.iterdir()}
    for figure in ("fig3-hub-angle", "fig4-tracking-error", "fig5-control", "fig6-sliding",
                   "fig7-observer-error"):
        assert f"example1-{figure}.png" in names
    assert "example1-tip-deflection.png" in names
    with open(out / "metrics.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["law"] for row in rows] == ["1", "2", "3", "4"]
    assert "The paper's claims" in (out / "metrics.md").read_text()


def test_paper_command_rejects_an_unknown_example(built: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "flexcosim", "paper", "--example", "3",
                             "--build", str(built)], capture_output=True, text=True)
    assert result.returncode != 0
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_robustness_rows_join_the_claims_table_with_the_measured_boundaries(built: Path,
                                                                           tmp_path: Path) -> None:
    """With the maps (here short: 2 s runs of the native FMUs, three of the axes, boundaries
    to 25 % of each axis, under both schemes, no combined mode), metrics.md's claims table gains Theorem 1's
    three rows per scheme as robustness.md states them, and metrics.csv/metrics.md a column per
    axis and scheme: each law's bounded bands, as in that scheme's boundaries table."""
    from flexcosim.paper.examples import write_metrics
    from flexcosim.paper.robustness import paper_axes, robustness_section

    if not (built / "ssp" / "native").is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    result = run_example(1, built, stop_time=2.0, native=True)
    mapped = [a for a in paper_axes() if a.name in ("plant.m_tip", "actuator", "disturbance")]
    _, rows = robustness_section(1, built, tmp_path / "robustness", native=True, stop_time=2.0,
                                 resolution=0.25, combined=0, axes=mapped)
    write_metrics(result, tmp_path, rows)
    summary = (tmp_path / "robustness" / "robustness.md").read_text().splitlines()
    metrics = (tmp_path / "metrics.md").read_text().splitlines()
    claims = [line for line in summary if line.startswith(("| Theorem 1", "| robust to"))]
    assert len(claims) == 6 and all(line in metrics for line in claims), metrics
    with open(tmp_path / "metrics.csv", newline="") as handle:
        table = list(csv.DictReader(handle))
    suffixes = {"1": "atsmc", "2": "cf-atsmc", "3": "astsmc", "4": "ladrc"}
    schemes = {"gauss-seidel": [a for a in rows.axes if not a.endswith(" (jacobi)")],
               "jacobi": [a for a in rows.axes if a.endswith(" (jacobi)")]}
    assert len(schemes["jacobi"]) == len(schemes["gauss-seidel"]) == 3
    for row in table:
        lines = [line for line in summary if line.startswith(f"| example1-{suffixes[row['law']]} |")]
        for line, axes in zip(lines, schemes.values(), strict=True):
            assert line.strip("| ").split(" | ")[1:] == [row[f"bounded {axis}"] for axis in axes], line
    assert table[0]["bounded actuator"] != "[0.1 (end), 1 (end)]"  # law 1: a measured boundary
