"""Bad options to run, study, sweep and robustness, refused before anything runs.

Each case is one a user meets without doing anything unusual: an integer axis with a non-integer
end, a boolean axis, a scale that swaps two bounds, a step longer than the run, a threshold that
calls every run diverged, a resolution floats cannot reach, a component step the size of the
run, a number written with underscores, a device as the archive, two kinds of batch in one
folder. Each must answer with one line naming the option, the value and what is allowed, and
exit 1.
Real FMUs through the ``flexcosim`` entry point.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flexcosim.cli.main import main
from flexcosim.runs.executor import LocalExecutor, available_cores
from flexcosim.runs.setup import SetupError
from flexcosim.runs.store import hold_store, release_store
from flexcosim.studies.robustness_axes import (
    Bracket,
    check_resolution,
    parse_axis,
    parse_scale,
    resolved,
)

REPO_ROOT = Path(__file__).resolve().parents[2]


def _archive(built: Path) -> str:
    return str(built / "ssp" / "example1-cf-atsmc.ssp")


def _refused(capsys: pytest.CaptureFixture, argv: list[str]) -> str:
    """Run the command line; it must exit 1 with one line on stderr, which is returned."""
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err
    return err


# -- robustness maps: axes the FMUs would refuse, thresholds that decide nothing ---------------
@pytest.mark.parametrize(("options", "says"), [
    (["--axis", "controller.law=1.5:5"], "controller.law is Integer in the FMU, so LOW and HIGH "
     "must be integers (got 1.5:5)"),
    (["--axis", "plant.n_modes=1:3.5:5"], "plant.n_modes is Integer in the FMU"),
    (["--scale", "modes=plant.n_modes:1:2"], "plant.n_modes is Integer in the FMU, and a scale "
     "multiplies it into non-integers"),
    (["--axis", "controller.use_measured_torque=0:1"],
     "controller.use_measured_torque is Boolean in the FMU"),
    (["--scale", "actuator=plant.tau_min,plant.tau_max:-1:1"],
     "at actuator = -1 (plant.tau_min = 10.5, plant.tau_max = -10) tau_min = 10.5 is out of "
     "range: tau_min < tau_max"),
    (["--steps", "0.001", "1e6", "--stop-time", "1"], "--steps 1e+06: longer than the run (1 s)"),
    (["--axis", "plant.m_tip=0.05:0.2:1"], "N = 1 grid points, need N >= 2"),
    (["--axis", "plant.m_tip=0.2:0.2"], "need finite numbers LOW < HIGH"),
    (["--axis", "plant.m_tip=0_1:0.2"], "LOW and HIGH must be numbers"),
    (["--axis", "plant.m_tip=0.05:0.2", "--bound", "-1"], "--bound -1: must be a finite number > 0"),
    (["--axis", "plant.m_tip=0.05:0.2", "--bound", "nan"], "--bound nan: must be a finite number"),
    (["--axis", "plant.m_tip=0.05:0.2", "--drift", "-1"], "--drift -1: must be a finite number >= 0"),
    (["--axis", "plant.m_tip=0.05:0.2", "--band", "-1"], "--band -1: must be a finite number > 0"),
    (["--axis", "plant.m_tip=0.05:0.2", "--step", "0"], "--step 0: must be a finite number > 0"),
    (["--axis", "plant.m_tip=0.05:0.2", "--resolution", "1e-300"],
     "--resolution 1e-300: finer than floats can bisect the axis plant.m_tip"),
    (["--axis", "plant.m_tip=0.05:0.2:20", "--max-runs", "5"], "raise the limit with --max-runs"),
    (["--axis", "plant.m_tip=0.05:0.2", "--stop-time", "1000", "--max-steps", "1e5"],
     "raise the limit with --max-steps"),
])
def test_a_map_refuses_what_it_cannot_map_in_one_line(built: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture,
                                                      options: list[str], says: str) -> None:
    out = tmp_path / "map"
    err = _refused(capsys, ["robustness", _archive(built), *options, "--out", str(out),
                            "--no-plots"])
    assert says in err
    assert not (out / "runs.jsonl").exists()  # refused before anything ran


def test_a_scale_inside_the_rules_is_accepted(built: Path) -> None:
    """The cross-rule check lets a valid scale through (factors > 0 keep tau_min < tau_max),
    and every axis of the paper's maps."""
    from flexcosim.paper.robustness import paper_axes
    from flexcosim.studies.robustness import RobustnessConfig, _check, _describe_archive

    archive = Path(_archive(built))
    axes = [parse_scale("torque=plant.tau_min,plant.tau_max:0.1:1"), *paper_axes()]
    config = RobustnessConfig([archive], axes, resolution=0.05)
    _check(config)
    described = _describe_archive(archive, config)
    assert described.nominal["torque"] == 1.0


def test_bisection_stops_where_floats_cannot_split_the_bracket() -> None:
    """A bracket between two adjacent doubles is resolved whatever the resolution: its
    midpoint is one of its ends, so bisecting on would run the same point for ever."""
    axis = parse_axis("plant.m_tip=0.05:0.2")
    low = 0.1
    bracket = Bracket(low, math.nextafter(low, 1.0))
    assert resolved(bracket, axis, 1e-300)
    assert not resolved(Bracket(0.1, 0.15), axis, 0.02)
    check_resolution([axis], 1e-9)  # fine, but well above rounding: accepted
    with pytest.raises(SetupError, match="finer than floats"):
        check_resolution([axis], 1e-15)


# -- numbers, archives, component steps ---------------------------------------------------------
def test_numbers_with_underscores_are_refused(built: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture) -> None:
    """float('0_1') is 1.0: a mistyped 0.1 must not run as a tip mass ten times larger."""
    err = _refused(capsys, ["run", _archive(built), "--set", "plant.m_tip=0_1",
                            "--output", str(tmp_path / "r.csv")])
    assert "--set plant.m_tip=0_1" in err and "not a number" in err
    err = _refused(capsys, ["sweep", _archive(built), "--vary", "plant.m_tip=0_1:0.2",
                            "--samples", "2", "--out", str(tmp_path / "s")])
    assert "--vary plant.m_tip=0_1:0.2: LOW and HIGH must be numbers" in err
    err = _refused(capsys, ["sweep", _archive(built), "--vary", "plant.m_tip=0_1,0.2",
                            "--samples", "2", "--out", str(tmp_path / "s")])
    assert "plant.m_tip=0_1" in err and "not a number" in err


@pytest.mark.parametrize(("command", "kind"), [
    (["run"], "fifo"), (["study", "--steps", "1e-3"], "device"),
    (["robustness", "--axis", "plant.m_tip=0.05:0.2"], "fifo")])
def test_a_device_or_fifo_as_the_archive_is_refused(tmp_path: Path, command: list[str],
                                                    kind: str) -> None:
    """Reading /dev/zero or a FIFO never ends: refused at once (the timeout fails a hang)."""
    if kind == "fifo":
        path = tmp_path / "system.ssp"
        os.mkfifo(path)
    else:
        path = Path("/dev/zero")
    name, *options = command
    done = subprocess.run([sys.executable, "-m", "flexcosim", name, str(path), *options,
                           "--out" if name != "run" else "--output", str(tmp_path / "out.csv")],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1
    assert f"{path}: not a regular file or a folder" in done.stderr


def test_component_steps_longer_than_the_run_are_refused(built: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    """N = 1e9 once filled 24 GB with a table of N entries; now it is refused at once, and
    the study's and sweep's controller steps likewise."""
    err = _refused(capsys, ["run", _archive(built), "--stop-time", "1", "--component-step",
                            "controller=1000000000", "--output", str(tmp_path / "r.csv")])
    assert "--component-step controller=1000000000: more than the run's 1000 base steps" in err
    assert not (tmp_path / "r.csv").exists()
    err = _refused(capsys, ["study", _archive(built), "--steps", "1e-3", "--controller-steps",
                            "10000", "--stop-time", "1", "--out", str(tmp_path / "st")])
    assert "--controller-steps 10000: longer than the run (1 s)" in err
    err = _refused(capsys, ["sweep", _archive(built), "--vary", "plant.m_tip=0.1:0.2",
                            "--samples", "2", "--controller-step", "10000", "--stop-time", "1",
                            "--out", str(tmp_path / "sw")])
    assert "--controller-step 10000: longer than the run (1 s)" in err


def test_multi_rate_with_a_huge_pattern_period_runs_alike_in_both_cores(
        built: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Multiples 997 and 991 repeat their pattern only every 988,027 steps (the least common
    multiple, once the size of a table); the pattern is computed from the step number now.
    The compiled core and the Python loop give the same file to the last bit."""
    outputs = []
    for core in ("python", "compiled"):
        output = tmp_path / f"{core}.csv"
        assert main(["run", _archive(built), "--stop-time", "2", "--component-step",
                     "controller=997", "--component-step", "reference=991", "--core", core,
                     "--output", str(output)]) == 0
        outputs.append(output.read_bytes())
    assert outputs[0] == outputs[1]
    assert "2001 rows, 2000 steps" in capsys.readouterr().out


# -- workers and output folders -----------------------------------------------------------------
def test_workers_are_capped_at_the_cores_with_one_line(built: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    """--workers 1000 once started 41 processes on 2 cores (28.8 s against 5.3 s with 2)."""
    executor = LocalExecutor(1000)
    assert executor.workers == available_cores() and executor.capped_from == 1000
    # refused by its step limit after the pool is set up: the cap's line, then the error's
    assert main(["sweep", _archive(built), "--vary", "plant.m_tip=0.1:0.2", "--samples", "2",
                 "--stop-time", "1", "--max-steps", "10", "--workers", "1000",
                 "--out", str(tmp_path / "sw"), "--no-plots"]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2
    assert f"--workers 1000: using {available_cores()}, one per core" in lines[0]
    assert "--max-steps" in lines[1]


def test_a_map_and_a_study_do_not_share_an_output_folder(built: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    """Their runs have the same keys and records of different forms: the second batch is
    refused in one line (it once failed with "error: 'suffix_max_e'")."""
    out = tmp_path / "shared"
    assert main(["study", _archive(built), "--steps", "2e-3", "--algorithms", "jacobi",
                 "--stop-time", "0.02", "--reference-step", "1e-3", "--out", str(out),
                 "--no-plots", "--workers", "1"]) == 0
    capsys.readouterr()
    err = _refused(capsys, ["robustness", _archive(built), "--axis", "plant.m_tip=0.05:0.2",
                            "--stop-time", "0.02", "--out", str(out), "--no-plots"])
    assert f"--out {out}: holds the runs of a study, not of a robustness" in err


def test_an_output_folder_is_held_by_one_batch_at_a_time(tmp_path: Path) -> None:
    """Two batches appending to one runs.jsonl at once would each run every run."""
    folder = tmp_path / "out"
    folder.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from flexcosim.runs.batch import hold_store; "
         f"hold_store({str(folder)!r}); print('held', flush=True); sys.stdin.read()"],
        cwd=REPO_ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(SetupError, match="another flexcosim is writing its runs there now"):
            hold_store(folder)
    finally:
        holder.communicate("", timeout=30)
    release_store(hold_store(folder))  # free again once the other process has ended


def test_a_second_study_into_a_busy_folder_is_refused_in_one_line(
        built: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "study"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from flexcosim.runs.batch import hold_store; "
         f"hold_store({str(out)!r}); print('held', flush=True); sys.stdin.read()"],
        cwd=REPO_ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        err = _refused(capsys, ["study", _archive(built), "--steps", "2e-3", "--stop-time",
                                "0.1", "--reference-step", "1e-3", "--out", str(out),
                                "--no-plots", "--workers", "1"])
        assert "another flexcosim is writing its runs there now" in err
        assert not (out / "runs.jsonl").exists()
    finally:
        holder.communicate("", timeout=30)
