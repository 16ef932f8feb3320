"""replace= and real_time= of the library (flexcosim.run, flexcosim.study, flexcosim.open;
docs/python-api.md#your-own-controller): the PD law as a Python object (tests/helpers/pd_law.py)
and as the PD controller FMU (tests/helpers/byo_fmus.py) run the same code on the same
doubles, so that their runs are equal to the bit, and neither is the archive's own run."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from pd_law import PdLaw

import flexcosim

ARCHIVE = "example1-cf-atsmc.ssp"
STOP = 0.3


def test_run_takes_the_pd_object_and_the_pd_fmu_alike(built: Path, pd_controller) -> None:
    archive = built / "ssp" / ARCHIVE
    law = PdLaw()
    by_object = flexcosim.run(archive, stop_time=STOP, replace={"controller": law})
    by_fmu = flexcosim.run(archive, stop_time=STOP, replace={"controller": pd_controller["good"]})
    own = flexcosim.run(archive, stop_time=STOP)
    assert by_object.ok and by_fmu.ok and len(by_object.data) == round(STOP / 1e-3) + 1
    assert by_object["plant.theta"].tobytes() == by_fmu["plant.theta"].tobytes()
    assert by_object["controller.u"].tobytes() == by_fmu["controller.u"].tobytes()
    assert not (by_object["controller.u"] == own["controller.u"]).all()
    assert law.y_previous is None  # the run stepped its own copy: the object given is untouched


def test_run_refuses_a_misfit_replacement_in_one_line(built: Path, pd_controller) -> None:
    archive = built / "ssp" / ARCHIVE
    with pytest.raises(flexcosim.FlexcosimError) as refusal:
        flexcosim.run(archive, stop_time=STOP, replace={"controller": pd_controller["wrong_unit"]})
    assert str(refusal.value) == ("flexcosim run: error: replacing 'controller' by "
                                  "PdController.fmu: 'controller.u' has unit 'rad', expected 'N.m'")
    with pytest.raises(flexcosim.FlexcosimError, match=r"replace=.*expected a mapping"):
        flexcosim.run(archive, replace="controller")  # type: ignore[arg-type]


def test_study_takes_the_pd_object_and_the_pd_fmu_alike(built: Path, pd_controller) -> None:
    archive = built / "ssp" / ARCHIVE

    def study(source: object) -> list[dict]:
        result = flexcosim.study(archive, [2e-3, 1e-3], algorithms=["jacobi"], stop_time=STOP,
                                 reference_step=1e-3, workers=1, replace={"controller": source})
        return [{k: v for k, v in row.items() if k not in ("key", "wall_time")}
                for row in result.runs]

    by_object, by_fmu = study(PdLaw()), study(pd_controller["good"])
    assert len(by_object) == 2 and all(row["status"] == "ok" for row in by_object)
    assert repr(by_object) == repr(by_fmu)


def test_robustness_takes_the_pd_object_and_the_pd_fmu_alike(built: Path, pd_controller) -> None:
    archive = built / "ssp" / ARCHIVE

    def bands(source: object) -> tuple[list, list]:
        result = flexcosim.robustness(archive, axis=["plant.m_tip=0:0.2:3"], stop_time=STOP,
                                      resolution=0.1, workers=1, replace={"controller": source})
        runs = [{k: v for k, v in row.items() if k not in ("key", "wall_time")}
                for row in result.runs]
        return runs, result.boundaries

    by_object, by_fmu = bands(PdLaw()), bands(pd_controller["good"])
    assert len(by_object[0]) >= 3
    assert repr(by_object) == repr(by_fmu)


def test_a_session_steps_the_pd_object_as_run_does(built: Path) -> None:
    """The in-process controller stepped one base step at a time in a session: run's rows to
    the bit; its state saved and restored with the FMUs'."""
    archive = built / "ssp" / "native" / ARCHIVE
    run = flexcosim.run(archive, stop_time=STOP, replace={"controller": PdLaw()})
    with flexcosim.open(archive, stop_time=STOP, replace={"controller": PdLaw()}) as session:
        session.step_until(0.1)
        saved = session.get_state()
        session.step_until(STOP)
        first = session.result().data.copy()
        session.set_state(saved)
        session.step_until(STOP)
        assert session["controller.u"] == first["controller.u"][-1]
        second = session.result().data
    assert first.tobytes() == run.data.tobytes() == second.tobytes()


def test_real_time_paces_the_run_and_reports(built: Path) -> None:
    archive = built / "ssp" / "native" / ARCHIVE
    started = time.perf_counter()
    result = flexcosim.run(archive, stop_time=0.2, real_time=1.0)
    assert time.perf_counter() - started >= 0.2
    assert result.ok and result.pacing is not None
    assert result.summary.endswith("; " + result.pacing.text())
    assert result.pacing.factor == 1.0 and result.pacing.steps >= 199
    with pytest.raises(flexcosim.FlexcosimError, match="--real-time 1: the compiled stepping core"):
        flexcosim.run(archive, stop_time=0.2, real_time=1.0, core="compiled")


SCRIPT_CLASS = """
import flexcosim

class Law:
    y = r = dr = ddr = tau_applied = u = e = 0.0
    def do_step(self, t, h):
        return True

try:
    flexcosim.study("build/ssp/example1-cf-atsmc.ssp", [1e-3], stop_time=0.1, workers=1,
                    replace={"controller": Law()})
except flexcosim.FlexcosimError as refusal:
    print(refusal)
"""


def test_a_batch_refuses_an_object_whose_class_the_script_defines(built: Path,
                                                                  tmp_path: Path) -> None:
    """The workers never import the script's __main__ (flexcosim.runs.executor): one line
    before any run, not every run dying in its worker."""
    (tmp_path / "build").symlink_to(built.resolve(), target_is_directory=True)
    (tmp_path / "script.py").write_text(SCRIPT_CLASS)
    done = subprocess.run([sys.executable, "script.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        "flexcosim study: error: replacing 'controller': a batch's worker processes do not run "
        "the script again, so they cannot rebuild a Law object whose class the script defines; "
        "define Law in a module of its own and import it from there"]


def test_a_session_paces_its_steps_with_real_time(built: Path) -> None:
    """Each step of a paced session waits until its time is due: 0.2 s of steps take at
    least 0.2 s of wall time, every step counted; the rows are the unpaced run's."""
    archive = built / "ssp" / "native" / ARCHIVE
    started = time.perf_counter()
    with flexcosim.open(archive, stop_time=0.2, real_time=1.0) as session:
        session.step_until(0.2)
        waited = time.perf_counter() - started
        pacing, result = session.pacing, session.result()
    assert waited >= 0.2
    assert pacing is not None and pacing.steps == 200 and pacing.factor == 1.0
    assert result.summary.endswith("; " + pacing.text())
    assert result.data.tobytes() == flexcosim.run(archive, stop_time=0.2).data.tobytes()
