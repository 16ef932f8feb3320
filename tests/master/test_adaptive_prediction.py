"""The prediction estimate of the adaptive macro step (the default), through FMI on the built
native archives (docs/cosimulation.md#adaptive-macro-step):

- on the pick-and-place archive, the step log shows longer accepted steps during the rests
  than during the moves;
- an accepted step costs exactly one fmi2DoStep per FMU and no state restore; a rejected one
  one doStep per FMU and one fmi2SetFMUstate per FMU (the calls counted at the FMUs' bound
  functions, not the master's own count);
- --rtol and --atol each change the run;
- a rejection's rollback is exact: a run with rejections gives the rows and FMU states of a
  run of its accepted steps alone (the same communication points, no estimate, no rollback).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master import adaptive as adaptive_module
from flexcosim.master.adaptive import AdaptiveSettings
from flexcosim.master.execution import Master
from flexcosim.master.step_log import read_step_log
from flexcosim.system.ssp import read_system

REPO = Path(__file__).resolve().parents[2]


def _native(built: Path, name: str) -> Path:
    path = built / "ssp" / "native" / name
    if not path.exists():
        pytest.skip("no native archives: the build found no C compiler")
    return path


def test_steps_are_longer_during_the_rests_than_during_the_moves(built: Path,
                                                                  tmp_path: Path) -> None:
    """Example 1, law 2, pick-and-place, 3.5 s at rtol = atol = 1e-2: moves over 1.0-1.4 s
    and 2.9-3.3 s, rests between (docs/model.md#reference-trajectories). The mean accepted
    step of the rest (from 0.1 s after a move to the next move) is at least 1.5 times that of
    the moves (measured 1.9 times: 0.91 ms against 0.48 ms)."""
    archive = _native(built, "example1-cf-atsmc-pick-and-place.ssp")
    csv = tmp_path / "pp.csv"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive), "--adaptive",
                           "--rtol", "1e-2", "--atol", "1e-2", "--stop-time", "3.5",
                           "--output", str(csv)], cwd=REPO, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    log = read_step_log(csv.with_name("pp.steps.csv"))
    accepted = log[log["accepted"] == 1]
    start, step = accepted["start"], accepted["step"]
    moving = ((start >= 1.0) & (start < 1.4)) | ((start >= 2.9) & (start < 3.3))
    resting = (start >= 1.5) & (start < 2.9)
    assert step[resting].mean() > 1.5 * step[moving].mean(), (step[resting].mean(),
                                                              step[moving].mean())


class _Counted:
    """Counts the calls of one bound FMI function and passes them on."""

    def __init__(self, call) -> None:
        self.call, self.count = call, 0

    def __call__(self, *args):
        self.count += 1
        return self.call(*args)


def test_an_accepted_step_costs_one_do_step_per_fmu(built: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """0.3 s from an initial step of 20 ms (the first attempts are rejected): per FMU,
    doSteps = accepted + rejected attempts and state restores = rejected attempts."""
    archive = _native(built, "example1-cf-atsmc.ssp")
    counters: dict[str, tuple[_Counted, _Counted]] = {}
    original = adaptive_module.AdaptiveLoop.__init__

    def counting(self, *args, **kwargs) -> None:
        original(self, *args, **kwargs)
        for instance in self.instances:
            do_step, restore = _Counted(instance.do_step_call), _Counted(instance.set_state)
            instance.do_step_call, instance.set_state = do_step, restore
            counters[instance.name] = (do_step, restore)

    monkeypatch.setattr(adaptive_module.AdaptiveLoop, "__init__", counting)
    settings = AdaptiveSettings(rtol=1e-3, atol=1e-3, initial_step=0.02)
    # the Python loop, whose calls go through the instances (the compiled loop takes the
    # same steps, tests/master/test_compiled_adaptive.py)
    result = Master(read_system(archive), adaptive=settings, core="python").run(stop_time=0.3)
    assert result.ok, result.error
    log = result.steps
    assert log.n_rejected > 0 and log.n_accepted > 50
    assert sorted(counters) == ["controller", "plant", "reference"]
    for do_step, restore in counters.values():
        assert do_step.count == log.n_accepted + log.n_rejected
        assert restore.count == log.n_rejected == log.rollbacks
    assert log.do_steps == 3 * (log.n_accepted + log.n_rejected)


def _run(archive: Path, rtol: float, atol: float, stop: float = 0.5):
    result = Master(read_system(archive),
                    adaptive=AdaptiveSettings(rtol=rtol, atol=atol)).run(stop_time=stop)
    assert result.ok, result.error
    return result


def test_rtol_and_atol_each_change_the_run(built: Path) -> None:
    """From rtol = atol = 1e-3 on 0.5 s, tightening either one ten times takes at least 5 %
    more accepted steps (measured 800 -> 890 with rtol, 1196 with atol: the exchanged values
    are of order 1, so rtol |value| and atol both weigh) and changes the recorded theta."""
    archive = _native(built, "example1-cf-atsmc.ssp")
    base = _run(archive, 1e-3, 1e-3)
    for rtol, atol in ((1e-4, 1e-3), (1e-3, 1e-4)):
        tighter = _run(archive, rtol, atol)
        assert tighter.steps.n_accepted > 1.05 * base.steps.n_accepted, (rtol, atol)
        end = (tighter.data["plant.theta"][-1], base.data["plant.theta"][-1])
        assert end[0] != end[1]


def _states_after(archive: Path, settings: AdaptiveSettings, stop: float):
    states: list[bytes] = []
    result = Master(read_system(archive), adaptive=settings).run(
        stop_time=stop, inspect=lambda wiring: states.extend(
            i.serialized_state() for i in wiring.instances))
    assert result.ok, result.error
    return result, states


@pytest.mark.parametrize("name", ["example1-cf-atsmc.ssp",
                                               "example1-ladrc-pick-and-place.ssp"])
def test_a_rejection_then_a_shorter_step_equals_a_run_of_the_accepted_steps(
        built: Path, name: str) -> None:
    """Rejected attempts (initial step 50 ms) are rolled back and retried shorter; the rows
    and every FMU's serialised state at the end are those of a run that takes only the
    accepted steps, to the bit."""
    archive = _native(built, name)
    settings = AdaptiveSettings(rtol=1e-3, atol=1e-3, initial_step=0.05)
    adaptive, states = _states_after(archive, settings, 0.4)
    log = adaptive.steps
    assert log.n_rejected > 0
    rejected = [i for i, ok in enumerate(log.accepted) if not ok]
    assert all(log.start[i + 1] == log.start[i] and log.length[i + 1] < log.length[i]
               for i in rejected)
    replay, replay_states = _states_after(archive, AdaptiveSettings(replay=tuple(log.points)), 0.4)
    assert replay.steps.rollbacks == 0 and replay.steps.n_rejected == 0
    assert np.array_equal(np.diff(replay.data["time"]), np.diff(adaptive.data["time"]))
    assert adaptive.data.tobytes() == replay.data.tobytes()
    assert states == replay_states


@pytest.mark.parametrize("core", ["python", "compiled"])
def test_a_tolerance_means_the_same_whatever_step_the_run_is_given(built: Path, core: str) -> None:
    """The weight (H / h0)^2 takes h0 from the archive's own step (1 ms), not from the run's:
    with the initial, smallest and largest steps given, runs given 0.5, 1 and 2 ms take the
    same steps to the bit (before, their mean steps were 0.30, 0.48 and 0.76 ms at 1e-3)."""
    archive = _native(built, "example1-cf-atsmc.ssp")
    settings = AdaptiveSettings(rtol=1e-3, atol=1e-3, initial_step=1e-3, min_step=1e-6,
                                max_step=0.1)
    logs = []
    for step in (5e-4, 1e-3, 2e-3):
        result = Master(read_system(archive), step_size=step, adaptive=settings,
                        core=core).run(stop_time=0.5)
        assert result.ok, result.error
        logs.append((result.steps.length, result.steps.error))
    assert read_system(archive).step_size == 1e-3
    assert logs[0] == logs[1] == logs[2] and len(logs[0][0]) > 100
