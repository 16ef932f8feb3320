"""The step-wise session (flexcosim.open, flexcosim.api.session): the same engine as run, to the
bit; its state saved and restored; the rule for a set on a connected input; one-line refusals."""

from __future__ import annotations

from pathlib import Path

import pytest

import flexcosim

STOP = 0.2


def _stepped_to_the_end(archive: Path, **options: object) -> flexcosim.RunResult:
    with flexcosim.open(archive, stop_time=STOP, **options) as session:
        while session.time < session.stop_time:
            session.step()
        return session.result()


@pytest.mark.parametrize("build", ["native", "pythonfmu"])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_a_session_stepped_to_the_end_is_run_to_the_bit(built: Path, build: str,
                                                        algorithm: str) -> None:
    """The session steps the Python loop one base step at a time; run takes the compiled core
    where there is one (auto), else the Python loop in one go: every row the same bytes."""
    folder = built / "ssp" / ("native" if build == "native" else "")
    archive = folder / "example1-cf-atsmc.ssp"
    stepped = _stepped_to_the_end(archive, algorithm=algorithm)
    run = flexcosim.run(archive, stop_time=STOP, algorithm=algorithm)
    assert stepped.ok and run.ok and len(run.data) == round(STOP / 1e-3) + 1
    assert stepped.columns == run.columns
    assert stepped.data.tobytes() == run.data.tobytes()


def test_multi_rate_and_extrapolation_step_as_run_does(built: Path) -> None:
    archive = built / "ssp" / "native" / "example1-ladrc.ssp"
    for options in ({"component_step": {"controller": 3}}, {"extrapolation": 2,
                                                            "algorithm": "jacobi"}):
        stepped = _stepped_to_the_end(archive, **options)
        run = flexcosim.run(archive, stop_time=STOP, core="python", **options)
        assert stepped.data.tobytes() == run.data.tobytes(), options


def test_a_saved_state_gives_the_same_continuation(built: Path) -> None:
    """get_state at 0.1 s, on to 0.2 s, back, on again: the same rows (the FMUs' states, the
    held Jacobi values and the extrapolation history all restored)."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    with flexcosim.open(archive, stop_time=STOP, algorithm="jacobi", extrapolation=1) as session:
        session.step_until(0.1)
        saved = session.get_state()
        first = session.step_until(0.2), session.result().data.copy()
        session.set_state(saved)
        assert session.time == pytest.approx(0.1) and len(session.result().data) == 101
        second = session.step_until(0.2), session.result().data
    assert first[0] == second[0] and first[1].tobytes() == second[1].tobytes()


def test_a_set_on_a_connected_input_lasts_until_the_next_exchange(built: Path) -> None:
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    with flexcosim.open(archive, stop_time=STOP) as session:
        session.step()
        session.set("plant.tau", 0.0)
        assert session["plant.tau"] == 0.0 != session["controller.u"]
        assert session.result()["plant.tau_applied"][-1] == 0.0  # the row shows the set value
        session.step()  # the plant held 0 over this step; the exchange wrote u again
        assert session["plant.tau"] == session["controller.u"]
        assert session["plant.tau_applied"] == session["plant.tau"]


def test_a_session_refuses_in_one_line(built: Path) -> None:
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    with flexcosim.open(archive, stop_time=0.002) as session:
        with pytest.raises(flexcosim.FlexcosimError, match=r"'plant\.thta': no such variable"):
            session["plant.thta"]
        with pytest.raises(flexcosim.FlexcosimError, match=r"step_until\(1\.0\): give a time"):
            session.step_until(1.0)
        session.step_until(0.002)
        with pytest.raises(flexcosim.FlexcosimError, match="no step is left"):
            session.step()
    with pytest.raises(flexcosim.FlexcosimError, match="the session is closed"):
        session.step()
    with pytest.raises(flexcosim.FlexcosimError, match=r"^flexcosim open: error: adaptive|algorithm"):
        flexcosim.open(archive, algorithm="gauss")


def test_an_fmu_that_fails_to_start_is_one_line_and_its_rows_stay(built: Path) -> None:
    """tau_min = 11 > tau_max passes set's range check and fails in the FMU at the start."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    with pytest.raises(flexcosim.FlexcosimError, match=r"^flexcosim open: error: plant: .*tau_min"):
        flexcosim.open(archive, stop_time=0.5, set={"plant.tau_min": 11})
    with flexcosim.open(archive, stop_time=0.01) as session:
        session.step()
    assert len(session.result().data) == 2  # readable after the session closed
