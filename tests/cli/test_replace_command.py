"""``flexcosim run --replace COMPONENT=PATH.fmu``: the archive's controller replaced by the PD
controller FMU of tests/helpers/byo_fmus.py, in real subprocesses
(docs/cosimulation.md#bring-your-own-controller)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master.result_files import read_csv

REPO_ROOT = Path(__file__).resolve().parents[2]
ARCHIVE = "example1-cf-atsmc.ssp"
STEP = 1e-3


def run(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", *arguments], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)


def pd_torque(data: np.ndarray, gain_p: float, gain_d: float) -> np.ndarray:
    """The PD law of tests/helpers/pd_law.py recomputed from the recorded rows, from row 2 on:
    the controller's row k holds e and u of its step from k - 1, whose inputs were the
    reference's row k - 1 and y = e_k + r_{k-1}."""
    e, r, dr = data["controller.e"], data["reference.r"], data["reference.dr"]
    y = e[1:] + r[:-1]                    # the input y of the step from row k - 1, k >= 1
    dy = (y[1:] - y[:-1]) / STEP          # its backward difference, k >= 2
    return -(gain_p * e[2:] + gain_d * (dy - dr[1:-1]))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_run_replace_runs_the_pd_fmu_in_place_of_the_controller(
        built: Path, pd_controller, tmp_path: Path, algorithm: str) -> None:
    """The recorded torque is the PD law's of the recorded angle and reference (to rounding,
    1e-9 N.m on torques of up to 30 N.m), and the dropped parameter values are listed."""
    output = tmp_path / "pd.csv"
    completed = run(str(built / "ssp" / ARCHIVE), "--stop-time", "1", "--algorithm", algorithm,
                    "--replace", f"controller={pd_controller['good']}", "--output", str(output))
    assert completed.returncode == 0, completed.stderr
    note, summary = completed.stdout.splitlines()
    assert note.startswith("controller: replaced by PdController.fmu; 21 parameter value(s) "
                           "bound to it dropped (PdController.fmu has no such parameter): ")
    assert summary.startswith(f"{output}: 1001 rows, 1000 steps of 0.001 s ({algorithm})")
    data = read_csv(output)
    assert np.max(np.abs(data["controller.u"][2:] - pd_torque(data, 30.0, 3.0))) <= 1e-9


def test_run_replace_then_set_sets_a_parameter_of_the_new_fmu(built: Path, pd_controller,
                                                              tmp_path: Path) -> None:
    output = tmp_path / "pd.csv"
    completed = run(str(built / "ssp" / ARCHIVE), "--stop-time", "0.2", "--replace",
                    f"controller={pd_controller['good']}", "--set", "controller.gain_p=10",
                    "--output", str(output))
    assert completed.returncode == 0, completed.stderr
    data = read_csv(output)
    assert np.max(np.abs(data["controller.u"][2:] - pd_torque(data, 10.0, 3.0))) <= 1e-9


@pytest.mark.parametrize("variant, option, message", [
    ("wrong_unit", None, "replacing 'controller' by PdController.fmu: 'controller.u' has unit "
                         "'rad', expected 'N.m'"),
    ("missing", None, "replacing 'controller' by PdController.fmu: 'controller.tau_applied' is "
                      "missing (the connection plant.tau_applied -> controller.tau_applied "
                      "needs an input)"),
    ("good", "controller", "--replace controller: expected COMPONENT=PATH.fmu"),
])
def test_run_replace_refuses_a_misfit_in_one_line_before_anything_runs(
        built: Path, pd_controller, tmp_path: Path, variant: str, option: str | None,
        message: str) -> None:
    output = tmp_path / "never.csv"
    completed = run(str(built / "ssp" / ARCHIVE), "--stop-time", "1", "--replace",
                    option or f"controller={pd_controller[variant]}", "--output", str(output))
    assert completed.returncode == 1
    assert completed.stderr.splitlines() == [f"flexcosim run: error: {message}"]
    assert not output.exists()


@pytest.mark.parametrize("texts, message", [
    (["controller=a.fmu", "controller=b.fmu"],
     "--replace controller=b.fmu: 'controller' is already replaced by a.fmu; give each "
     "component once"),
    (["=a.fmu"], "--replace =a.fmu: expected COMPONENT=PATH.fmu"),
])
def test_replace_options_are_checked_as_they_are_parsed(texts: list[str], message: str) -> None:
    from flexcosim.cli.replacing import replacement_mapping
    from flexcosim.system.model import SystemDefinitionError

    with pytest.raises(SystemDefinitionError) as refusal:
        replacement_mapping(texts)
    assert str(refusal.value) == message
