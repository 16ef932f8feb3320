"""The adaptive macro step (flexcosim.master.adaptive) on the built archives, through FMI.

- rollbacks are exact: an adaptive run (rejections and, with step doubling, a rollback in
  every step) leaves every FMU's serialised state and every recorded value exactly as a
  run that takes only the accepted macro steps (a replay, no estimate, no rollback);
- deterministic: the same run twice gives the same rows and step log to the bit;
- multi-rate: a controller with a fixed period of 5 base steps steps only on its instants;
- the tolerance loop: the RMS error of theta against a fine fixed-step reference
  (Gauss-Seidel at 1e-5 s) falls as rtol = atol goes from 1e-3 to 1e-6;
- the fallback without rollback accepts and shrinks; the command line's summary and side file;
- libcosim's ecco runs the archive on its power bond (tests/helpers/libcosim_runs.py).
The native archives are used (the pythonfmu ones give the same results bit for bit,
tests/fmus/test_native_fmus.py, and run several times slower).
"""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master.adaptive import AdaptiveSettings
from flexcosim.master.execution import Master
from flexcosim.packaging.fmus import HUB_POWER_BOND
from flexcosim.system.ssp import read_system

ARCHIVE = "example1-cf-atsmc.ssp"
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def archive(built: Path) -> Path:
    path = built / "ssp" / "native" / ARCHIVE
    if not path.exists():
        pytest.skip("no native archives: the build found no C compiler")
    return path


def _run(archive: Path, settings: AdaptiveSettings, stop: float, algorithm: str = "gauss-seidel",
         multiples: dict[str, int] | None = None, extrapolation: int = 0):
    """(result, the serialised states of every FMU after the last step)."""
    system = read_system(archive)
    for name, multiple in (multiples or {}).items():
        system.components[name].step_multiple = multiple
    states: list[bytes] = []
    master = Master(system, algorithm=algorithm, adaptive=settings, extrapolation=extrapolation)
    result = master.run(stop_time=stop, inspect=lambda wiring: states.extend(
        i.serialized_state() for i in wiring.instances))
    assert result.ok, result.error
    return result, states


@pytest.mark.parametrize("algorithm, estimate, multiples, tolerance, extrapolation", [
    ("gauss-seidel", "doubling", None, 1e-4, 0),
    ("jacobi", "extrapolation", None, 1e-2, 0),
    ("gauss-seidel", "doubling", {"controller": 5}, 1e-4, 0),
    ("gauss-seidel", "doubling", None, 1e-2, 1),
    ("jacobi", "extrapolation", None, 1e-2, 2),
])
def test_rollbacks_leave_the_states_of_a_run_of_the_accepted_steps(archive, algorithm, estimate,
                                                                     multiples, tolerance,
                                                                     extrapolation) -> None:
    # initial step 20 ms: the first attempts are far too long and are rejected; with
    # extrapolation the rollback restores the extrapolators' past points too
    settings = AdaptiveSettings(rtol=tolerance, atol=tolerance, estimate=estimate,
                                initial_step=0.02)
    adaptive, states = _run(archive, settings, 0.3, algorithm, multiples, extrapolation)
    assert adaptive.steps.rollbacks > 0
    # with a fixed-period controller the plant's steps are cut to 5 ms and none is rejected
    assert adaptive.steps.n_rejected > 0 or multiples
    replay_settings = AdaptiveSettings(replay=tuple(adaptive.steps.points), estimate=estimate)
    replay, replay_states = _run(archive, replay_settings, 0.3, algorithm, multiples,
                                 extrapolation)
    assert replay.steps.rollbacks == 0
    assert adaptive.data.tobytes() == replay.data.tobytes()
    assert states == replay_states


def test_an_adaptive_run_is_deterministic(archive: Path, tmp_path: Path) -> None:
    outputs = []
    for attempt in range(2):
        csv = tmp_path / f"run{attempt}.csv"
        subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive), "--adaptive",
                        "--stop-time", "0.2", "--rtol", "1e-4", "--output", str(csv)],
                       check=True, cwd=REPO, capture_output=True, text=True)
        outputs.append((csv.read_bytes(), csv.with_name(csv.stem + ".steps.csv").read_bytes()))
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize("estimate", ["extrapolation", "doubling"])
def test_a_fixed_period_controller_steps_only_on_its_instants(archive: Path, estimate: str) -> None:
    # extrapolation: only the plant's input from the controller varies, held by design between
    # the instants, so the steps grow to the period; doubling also sees the plant's own steps
    settings = AdaptiveSettings(rtol=1e-3, atol=1e-3, estimate=estimate)
    result, _ = _run(archive, settings, 0.1, multiples={"controller": 5})
    time, u = result.data["time"], result.data["controller.u"]
    changed = time[1:][np.diff(u) != 0.0]
    assert len(changed) > 10
    periods = changed / 5e-3
    assert np.all(np.abs(periods - np.round(periods)) < 1e-9)
    instants = np.arange(0.0, 0.1 + 1e-12, 5e-3)
    assert all(np.any(np.abs(time - t) < 1e-12) for t in instants)
    assert len(time) > len(instants)  # the plant took steps of its own in between


def _rms_theta(data: np.ndarray, reference: np.ndarray) -> float:
    grid = reference["time"]
    theta = np.interp(grid, data["time"], data["plant.theta"])
    return float(np.sqrt(np.mean((theta - reference["plant.theta"]) ** 2)))


def test_the_achieved_error_follows_the_tolerance(archive: Path) -> None:
    """rtol = atol 1e-3 ... 1e-6 on 0.1 s: every decade of tolerance lowers the RMS error of
    theta against Gauss-Seidel at 1e-5 s (sampled every 1 ms), at growing cost."""
    fine = Master(read_system(archive), step_size=1e-5, algorithm="gauss-seidel",
                  output_interval=1e-3).run(stop_time=0.1)
    errors, work = [], []
    for tol in (1e-3, 1e-4, 1e-5, 1e-6):
        result, _ = _run(archive, AdaptiveSettings(rtol=tol, atol=tol), 0.1)
        errors.append(_rms_theta(result.data, fine.data))
        work.append(result.steps.do_steps)
    assert all(a > b for a, b in itertools.pairwise(errors)), errors
    assert all(a < b for a, b in itertools.pairwise(work)), work


def test_without_rollback_steps_are_accepted_and_shrink(archive: Path) -> None:
    settings = AdaptiveSettings(rtol=1e-2, atol=1e-2, estimate="extrapolation", rollback=False,
                                initial_step=0.02)
    result, _ = _run(archive, settings, 0.1)
    log = result.steps
    assert log.rollbacks == 0 and log.n_rejected == 0
    over = [i for i, e in enumerate(log.error) if e > 1.0]
    assert over and all(log.length[i + 1] < log.length[i] for i in over if i + 1 < len(log.length))
    with pytest.raises(Exception, match="doubling needs fmi2GetFMUstate"):
        _run(archive, AdaptiveSettings(estimate="doubling", rollback=False), 0.1)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", *args], cwd=REPO,
                          capture_output=True, text=True)


@pytest.mark.slow
def test_the_run_command_reports_the_counts_and_writes_the_step_log(archive: Path,
                                                                      tmp_path: Path) -> None:
    csv = tmp_path / "a.csv"
    done = _cli(str(archive), "--adaptive", "--stop-time", "0.2", "--output", str(csv),
                "--plot", str(tmp_path / "a.png"))
    assert done.returncode == 0, done.stderr
    assert " accepted, " in done.stdout and " rejected macro steps, " in done.stdout
    assert " doSteps, " in done.stdout and " rollbacks" in done.stdout
    log = np.genfromtxt(tmp_path / "a.steps.csv", delimiter=",", names=True)
    assert set(log.dtype.names) == {"start", "step", "error", "accepted"}
    assert (tmp_path / "a.steps.png").stat().st_size > 10_000
    refused = _cli(str(archive), "--adaptive", "--error-estimate", "doubling", "--core",
                   "compiled", "--output", str(csv))
    assert refused.returncode == 1 and "not an error estimate other than prediction" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    # the error cannot fall below 1 at --min-step: ten steps there, then one line, rows kept
    stuck = _cli(str(archive), "--adaptive", "--rtol", "1e-8", "--atol", "1e-8", "--min-step",
                 "1e-3", "--initial-step", "1e-3", "--stop-time", "0.1", "--output", str(csv))
    assert stuck.returncode == 1, stuck.stderr
    assert stuck.stderr.strip().splitlines() == [stuck.stderr.strip()]
    assert "at --min-step 0.001 s for 10 steps in a row" in stuck.stderr
    assert len(np.genfromtxt(csv, delimiter=",", names=True)) == 10  # t = 0, then 9 steps
    refused = _cli(str(archive), "--min-step", "1e-5", "--output", str(csv))
    assert refused.returncode == 1 and "--min-step 1e-05: only with --adaptive" in refused.stderr


def test_libcosim_ecco_runs_the_archive_on_its_power_bond(archive: Path) -> None:
    """The power bond comes back from the archive; ecco varies its step, and its theta
    approaches our fixed Gauss-Seidel run at 1 ms as its tolerance tightens: within 1e-3 rad
    RMS at rtol = atol = 1e-4 (measured 7.7e-4; Gauss-Seidel at 1 ms is itself 3.8e-4 rad from
    a run at 1e-5 s, Jacobi at 1 ms 1.5e-3 rad; at rtol 1e-3 ecco's steps reach 8 ms and
    its error 2.9e-3 rad)."""
    pytest.importorskip("libcosimpy")  # no wheel of 0.0.6 or newer for Python 3.10
    from libcosim_runs import run_ecco

    assert read_system(archive).power_bonds == [HUB_POWER_BOND]
    ours = Master(read_system(archive), algorithm="gauss-seidel").run(stop_time=1.0)
    errors = []
    for tol in (1e-3, 1e-4):
        ecco = run_ecco(archive, 1.0, ["plant.theta"], rtol=tol, atol=tol)
        steps = np.diff(ecco.time)
        assert steps.max() > 2 * steps.min()
        theta = np.interp(ecco.time, ours.data["time"], ours.data["plant.theta"])
        errors.append(float(np.sqrt(np.mean((ecco.values["plant.theta"] - theta) ** 2))))
    assert errors[1] < errors[0] and errors[1] < 1e-3, errors


def test_extrapolation_over_unequal_steps_lowers_the_adaptive_error(archive: Path) -> None:
    """LADRC read as the continuous law, 0.1 s, rtol = atol = 1e-4, step doubling: with
    --extrapolation 1 (Lagrange through the unequal past points, the mean over each attempt)
    the coupling is second order, so the doubling estimate sees a smaller local error and
    takes longer steps: the RMS error of theta against Gauss-Seidel at 1e-5 s with K = 1 is
    below that of the held inputs at the same tolerance for a fraction of the doSteps
    (measured 3.9e-6 -> 1.6e-6 rad, 20,871 -> 3,861 doSteps; at rtol = atol = 1e-5, K = 1
    gives 3.4e-7 at 8,244, the held inputs at 1e-6 3.9e-7 at 209,061)."""
    ladrc = archive.with_name("example1-ladrc.ssp")

    def system():
        loaded = read_system(ladrc)
        loaded.components["controller"].parameters["reading"] = 2
        return loaded

    fine = Master(system(), step_size=1e-5, algorithm="gauss-seidel", output_interval=1e-3,
                  extrapolation=1).run(stop_time=0.1)
    errors, work = [], []
    for order in (0, 1):
        result = Master(system(), algorithm="gauss-seidel", extrapolation=order,
                        adaptive=AdaptiveSettings(rtol=1e-4, atol=1e-4, estimate="doubling")
                        ).run(stop_time=0.1)
        assert result.ok, result.error
        errors.append(_rms_theta(result.data, fine.data))
        work.append(result.steps.do_steps)
    assert errors[1] < errors[0] / 2, errors
    assert work[1] < work[0] / 3, work
