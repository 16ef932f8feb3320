"""Batches with a replaced controller (docs/cosimulation.md#bring-your-own-controller): the PD
controller FMU of tests/helpers/byo_fmus.py and the same law as a Python object
(tests/helpers/pd_law.py) through a step-size study and a robustness map in worker
processes, each carrying the replacement in its run specs. The FMU and the object run the
same code on the same doubles: their runs' measures are equal to the bit, and a replaced
system's runs are not the archive's (the keys tell them apart)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pd_law import PdLaw

from flexcosim.runs.setup import SetupError
from flexcosim.studies.robustness import RobustnessConfig, parse_axis, run_robustness
from flexcosim.studies.step_size import StudyConfig, run_study

ARCHIVE = "example1-cf-atsmc.ssp"
REPO_ROOT = Path(__file__).resolve().parents[2]


def _study(archive: Path, out: Path, replace: dict) -> list[dict]:
    config = StudyConfig(ssp=archive, steps=[2e-3, 1e-3], algorithms=["jacobi", "gauss-seidel"],
                         stop_time=0.5, reference_step=1e-3, replace=replace)
    return run_study(config, out=out, workers=2).runs


def _without_keys(rows: list[dict]) -> str:
    """The rows but their keys and wall times, as JSON (NaN equal to NaN)."""
    return json.dumps([{k: v for k, v in row.items() if k not in ("key", "wall_time")}
                       for row in rows], sort_keys=True)


def test_a_study_runs_the_pd_fmu_and_the_pd_object_alike(built: Path, pd_controller,
                                                         tmp_path: Path) -> None:
    archive = built / "ssp" / ARCHIVE
    by_fmu = _study(archive, tmp_path / "fmu", {"controller": pd_controller["good"]})
    by_object = _study(archive, tmp_path / "object", {"controller": PdLaw()})
    own = _study(archive, tmp_path / "own", {})
    assert all(row["status"] == "ok" for row in by_fmu + by_object)
    assert _without_keys(by_fmu) == _without_keys(by_object)
    assert {r["key"] for r in by_fmu}.isdisjoint(r["key"] for r in own)
    assert [r["rms_error"] for r in by_fmu] != [r["rms_error"] for r in own]


def _map(archive: Path, out: Path, replace: dict) -> list[dict]:
    config = RobustnessConfig(archives=[archive], axes=[parse_axis("plant.m_tip=0:0.2:3")],
                              stop_time=0.5, resolution=0.1, replace=replace)
    return run_robustness(config, out=out, workers=2).runs


def test_a_robustness_map_runs_the_pd_fmu_and_the_pd_object_alike(built: Path, pd_controller,
                                                                  tmp_path: Path) -> None:
    archive = built / "ssp" / ARCHIVE
    by_fmu = _map(archive, tmp_path / "fmu", {"controller": pd_controller["good"]})
    by_object = _map(archive, tmp_path / "object", {"controller": PdLaw()})
    assert len(by_fmu) >= 3
    assert _without_keys(by_fmu) == _without_keys(by_object)


def test_a_misfit_replacement_is_refused_before_any_run(built: Path, pd_controller,
                                                        tmp_path: Path) -> None:
    with pytest.raises(SetupError) as refusal:
        _study(built / "ssp" / ARCHIVE, tmp_path / "never", {"controller": pd_controller["wrong_unit"]})
    assert str(refusal.value) == ("replacing 'controller' by PdController.fmu: 'controller.u' has "
                                  "unit 'rad', expected 'N.m'")
    assert not (tmp_path / "never" / "runs.jsonl").exists()


@pytest.mark.parametrize("command", ["study", "sweep", "robustness"])
def test_every_batch_command_takes_replace(built: Path, pd_controller, tmp_path: Path,
                                           command: str) -> None:
    options = {"study": ["--steps", "1e-3"],
               "sweep": ["--vary", "plant.m_tip=0:0.1", "--samples", "2"],
               "robustness": ["--axis", "plant.m_tip=0:0.1:2"]}[command]
    completed = subprocess.run(
        [sys.executable, "-m", "flexcosim", command, str(built / "ssp" / ARCHIVE), *options,
         "--stop-time", "0.2", "--replace", f"controller={pd_controller['wrong_unit']}",
         "--out", str(tmp_path / "out")], cwd=REPO_ROOT, capture_output=True, text=True,
        timeout=300)
    assert completed.returncode == 1
    assert completed.stderr.splitlines() == [
        f"flexcosim {command}: error: replacing 'controller' by PdController.fmu: 'controller.u' "
        "has unit 'rad', expected 'N.m'"]


def test_an_object_the_workers_cannot_receive_is_refused_in_one_line(built: Path,
                                                                     tmp_path: Path) -> None:
    class LocalPd(PdLaw):  # a class local to a function cannot be pickled
        pass

    with pytest.raises(SetupError) as refusal:
        _study(built / "ssp" / ARCHIVE, tmp_path / "never", {"controller": LocalPd()})
    message = str(refusal.value)
    assert message.startswith("replacing 'controller': a batch's worker processes receive the "
                              "LocalPd object pickled, and it cannot be (")
    assert "\n" not in message and not (tmp_path / "never" / "runs.jsonl").exists()
