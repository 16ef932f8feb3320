"""``flexcosim export SSP --replace COMPONENT=PATH.fmu --out NEW.ssp``: the archive with the PD
controller FMU of tests/helpers/byo_fmus.py in place of its controller, run in FMPy's
``fmpy.ssp.simulation.simulate_ssp`` (FMPy 0.3.32) and in our master, Jacobi
(docs/cosimulation.md#bring-your-own-controller).

simulate_ssp starts every connector at 0 and ignores the parameter bindings (the FMU copies
carry the archive's values: docs/hosting.md#fmpy), and its row t holds the values after the
step from t, our row t + h. The source archive here is Example 1 with the plant starting at
rest on the reference (theta0 = dtheta0 = 0, baked into its FMU copy), where the zero start
is no different from ours: the PD law's first torque is 0 in both hosts (e = 0, and its first
step takes dy = dr). The runs then differ only in the times: simulate_ssp sums its steps
(t += h), we form t0 + k h, apart by up to k ulps (about 5e-12 s at 5 s), which the
reference and the disturbance see. Tolerances: 1e-11 rad on theta and 1e-9 N.m on u
(measured 2.5e-13 rad and 2.2e-12 N.m over 5 s).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master.execution import Master
from flexcosim.packaging.fmus import with_start_values
from flexcosim.system.model import SystemDefinitionError
from flexcosim.system.replacement import export_system
from flexcosim.system.ssp import read_system, write_ssp

REPO_ROOT = Path(__file__).resolve().parents[2]
STOP_TIME, STEP = 5.0, 1e-3
THETA_TOLERANCE, U_TOLERANCE = 1e-11, 1e-9


@pytest.fixture(scope="module")
def at_rest(built: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 1 (law 2) with the plant starting at rest: theta0 = dtheta0 = 0."""
    folder = tmp_path_factory.mktemp("at-rest")
    system = read_system(built / "ssp" / "example1-cf-atsmc.ssp")
    plant = system.components["plant"]
    plant.parameters.update(theta0=0.0, dtheta0=0.0)
    plant.fmu = with_start_values(plant.fmu, folder / plant.fmu.name, plant.parameters)
    return write_ssp(system, folder / "example1-at-rest.ssp")


def test_the_exported_archive_runs_in_fmpy_simulate_ssp_as_in_our_master(
        at_rest: Path, pd_controller, tmp_path: Path) -> None:
    from fmpy.ssp.simulation import simulate_ssp

    exported = tmp_path / "with-pd.ssp"
    completed = subprocess.run(
        [sys.executable, "-m", "flexcosim", "export", str(at_rest), "--replace",
         f"controller={pd_controller['good']}", "--out", str(exported)],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.splitlines()[-1] == str(exported)
    theirs = simulate_ssp(str(exported), stop_time=STOP_TIME, step_size=STEP)
    ours = Master(read_system(exported), step_size=STEP, algorithm="jacobi").run(
        stop_time=STOP_TIME).data
    assert len(theirs) == len(ours) - 1 == round(STOP_TIME / STEP)
    assert np.max(np.abs(theirs["plant.theta"] - ours["plant.theta"][1:])) <= THETA_TOLERANCE
    assert np.max(np.abs(theirs["controller.u"] - ours["controller.u"][1:])) <= U_TOLERANCE
    assert np.max(np.abs(ours["controller.u"])) > 1.0  # the PD law acts: a test that can fail


def test_the_exported_archive_runs_in_our_master_as_the_replaced_source(
        at_rest: Path, pd_controller, tmp_path: Path) -> None:
    """Reading the export back gives the replaced system's run to the bit."""
    exported, _ = export_system(at_rest, tmp_path / "with-pd.ssp",
                                {"controller": pd_controller["good"]})
    replaced = read_system(at_rest)
    from flexcosim.system.replacement import replace_components

    replace_components(replaced, {"controller": pd_controller["good"]})
    runs = [Master(system, step_size=STEP, algorithm="jacobi").run(stop_time=0.5).data
            for system in (read_system(exported), replaced)]
    assert runs[0].tobytes() == runs[1].tobytes()


@pytest.mark.parametrize("out, source, message", [
    ("new.zip", "fmu", "--out {tmp}/new.zip: give a file name ending in .ssp"),
    ("new.ssp", "object", "replacing 'controller': an in-process component cannot be written "
                          "into an .ssp archive; give an FMU"),
])
def test_export_refuses_in_one_line(at_rest: Path, pd_controller, tmp_path: Path, out: str,
                                    source: str, message: str) -> None:
    from pd_law import PdLaw

    replacement = pd_controller["good"] if source == "fmu" else PdLaw()
    with pytest.raises(SystemDefinitionError) as refusal:
        export_system(at_rest, tmp_path / out, {"controller": replacement})
    assert str(refusal.value) == message.format(tmp=tmp_path)
    assert not (tmp_path / out).exists()
