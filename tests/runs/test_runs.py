"""Studies and sweeps under interruption, absurd options and damaged files (flexcosim.runs).

Real signals on real ``flexcosim`` subprocesses with real worker processes; real FMUs. Each
finding is one test: an interrupted study keeps its finished runs and resumes, workers never
outlive their parent, options are refused before anything runs, damaged result files are
redone, a study inside its own input resumes, FMU messages stay off the terminal.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from flexcosim.cli.main import main
from flexcosim.files import atomic_file
from flexcosim.runs.checks import Limits
from flexcosim.runs.run import RunSpec
from flexcosim.runs.setup import SetupError
from flexcosim.studies.sweep import SweepConfig, parse_variation, plan_sweep

REPO_ROOT = Path(__file__).resolve().parents[2]

#: A small study: 2 x 2 grid runs and one reference, about a second each.
SMALL_STUDY = ["--steps", "1e-3", "2e-3", "--stop-time", "2", "--reference-step", "5e-4",
               "--no-plots"]
SMALL_TOTAL = 5


def _archive(built: Path) -> Path:
    return built / "ssp" / "example1-cf-atsmc.ssp"


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", *args], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=timeout)


def _counts(stdout: str) -> tuple[int, int]:
    executed, reused = re.search(r"(\d+) runs executed, (\d+) reused", stdout).groups()
    return int(executed), int(reused)


def _journal_keys(out: Path) -> set[str]:
    journal = out / "runs.jsonl"
    if not journal.is_file():
        return set()
    return {json.loads(line)["key"] for line in journal.read_text().splitlines() if line.strip()}


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_study(built: Path, out: Path, workers: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "flexcosim", "study", str(_archive(built)), *SMALL_STUDY,
         "--workers", str(workers), "--out", str(out)],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)


def _wait_for(condition, process: subprocess.Popen, seconds: float = 90) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and process.poll() is None:
        if condition():
            return
        time.sleep(0.02)
    assert process.poll() is None, "the study ended before it could be interrupted"
    raise AssertionError("the study did not reach the point of interruption")


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_study_keeps_finished_runs_and_resumes(built: Path, tmp_path: Path,
                                                           signum: int, status: int) -> None:
    out = tmp_path / "study"
    process = _start_study(built, out, workers=2)
    try:
        _wait_for(lambda: len(_journal_keys(out)) >= 1, process)
        if signum == signal.SIGINT:
            os.killpg(process.pid, signum)  # Ctrl-C: the whole foreground group
        else:
            os.kill(process.pid, signum)
        _, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == status
    assert stderr.count("\n") == 1 and "interrupted by" in stderr and "resumes" in stderr
    assert "Traceback" not in stderr
    kept = _journal_keys(out)
    assert 1 <= len(kept) < SMALL_TOTAL
    done = _cli("study", str(_archive(built)), *SMALL_STUDY, "--workers", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert _counts(done.stdout) == (SMALL_TOTAL - len(kept), len(kept))


def test_workers_and_resource_tracker_die_with_a_killed_parent(built: Path, tmp_path: Path) -> None:
    process = _start_study(built, tmp_path / "study", workers=2)
    try:
        _wait_for(lambda: len(_children(process.pid)) >= 3, process)  # 2 workers + the tracker
        children = _children(process.pid)
        time.sleep(0.5)  # the workers are set up and running
        process.kill()  # SIGKILL of the parent alone: no chance to clean up
        process.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(pid) for pid in children):
            time.sleep(0.05)
        assert not [pid for pid in children if _alive(pid)]
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)


@pytest.mark.slow
def test_damaged_or_missing_result_files_are_reported_and_redone(built: Path,
                                                                 tmp_path: Path) -> None:
    out = tmp_path / "study"
    args = ["study", str(_archive(built)), *SMALL_STUDY, "--workers", "2", "--out", str(out)]
    assert _cli(*args).returncode == 0
    damaged, missing = sorted((out / "runs").glob("*.npz"))[:2]
    damaged.write_bytes(damaged.read_bytes()[:100])  # truncated, as a full disk would leave it
    missing.unlink()
    again = _cli(*args)
    assert again.returncode == 0, again.stderr
    lines = again.stderr.splitlines()
    assert len(lines) == 2 and "Traceback" not in again.stderr
    assert any(str(damaged) in line and "damaged" in line for line in lines)
    assert any(str(missing) in line and "missing" in line for line in lines)
    assert _counts(again.stdout) == (2, SMALL_TOTAL - 2)
    with np.load(damaged) as archive:  # rewritten whole
        assert len(archive["time"]) > 100


def test_study_with_its_output_inside_the_unpacked_archive_resumes(built: Path,
                                                                   tmp_path: Path) -> None:
    folder = tmp_path / "unpacked"
    with zipfile.ZipFile(_archive(built)) as zf:
        zf.extractall(folder)
    args = ["study", str(folder), "--steps", "2e-3", "--algorithms", "gauss-seidel",
            "--stop-time", "1", "--no-plots", "--workers", "1", "--out", str(folder / "study")]
    assert _counts(_cli(*args).stdout) == (2, 0)
    assert _counts(_cli(*args).stdout) == (0, 2)


def test_fmu_messages_go_to_the_run_record_not_the_terminal(built: Path, tmp_path: Path) -> None:
    args = ["sweep", str(_archive(built)), "--vary", "plant.max_internal_step=1,0.002",
            "--grid", "1", "--stop-time", "0.5", "--workers", "1", "--no-plots"]
    quiet = _cli(*args, "--out", str(tmp_path / "quiet"))
    assert quiet.returncode == 0 and quiet.stderr == ""
    records = [json.loads(line) for line in (tmp_path / "quiet" / "runs.jsonl").read_text()
               .splitlines()]
    logs = {r["spec"]["parameters"][0][1]: r["log"] for r in records}
    assert any("max_internal_step" in line for line in logs[1]) and logs[0.002] == []
    verbose = _cli(*args, "--out", str(tmp_path / "verbose"), "--verbose")
    assert "max_internal_step = 1 is out of range" in verbose.stderr


@pytest.mark.parametrize(("args", "expected"), [
    (["study", "--steps", "1e-3", "--transient", "30", "--stop-time", "20"], "--transient 30"),
    (["study", "--steps", "1e-3", "--transient", "-1"], "--transient -1"),
    (["study", "--steps", "1e-3", "--bound", "-0.5"], "--bound -0.5"),
    (["study", "--steps", "1e-3", "--controller", "nosuch"], "--controller nosuch"),
    (["study", "--steps", "1e-3", "--reference-step", "2e-3"], "--reference-step 0.002"),
    (["study", "--steps", "1e-3", "--controller-steps", "0"], "--controller-steps 0"),
    (["study", "--steps", "1e-300"], "--max-steps"),
    (["study", "--steps", "1e-3", "--set", "plant.nosuch=1"], "--set plant.nosuch=1"),
    (["study", "--steps", "1e-3", "--set", "plant.m_tip=abc"],
     "--set plant.m_tip=abc: plant.m_tip is Real in the FMU, and 'abc' is not a number"),
    (["study", "--steps", "1e-3", "--set", "plant.tau=1"], "driven by the connection"),
    (["study", "--steps", "1e-3", "--set", "plant.m_tip=nan"],
     "--set plant.m_tip=nan: m_tip must be a finite number"),
    (["study", "--steps", "1e-3", "--set", "plant.n_modes=1e300"], "does not fit an fmi2Integer"),
    (["study", "--steps", "1e-3", "--set", "plant.m_tip=1" + "0" * 400], "beyond a double"),
    (["sweep", "--vary", "plant.m_tip=0:1", "--samples", "2", "--step", "0"], "--step 0"),
    (["sweep", "--vary", "plant.nosuch=0:1", "--samples", "2"], "--vary plant.nosuch"),
    (["sweep", "--vary", "plant.tau=0:1", "--samples", "2"],
     "--vary plant.tau=0:1: plant.tau is driven by the connection controller.u -> plant.tau"),
    (["sweep", "--vary", "plant.m_tip=0:1", "--samples", "2", "--seed", "-1"], "--seed -1"),
    (["sweep", "--vary", "plant.m_tip=0:1", "--vary", "plant.EI=1:2", "--vary",
      "plant.d_cos=0:1", "--grid", "1000"], "--max-runs"),
    (["sweep", "--vary", "plant.m_tip=0:1", "--samples", "20001"], "--max-runs"),
    (["study", "--steps", "1e-3", "--set", "plant.n_modes=4"],
     "--set plant.n_modes=4: n_modes = 4 is outside the range its FMU declares (1 to 3)"),
    (["sweep", "--vary", "plant.m_tip=-1:0.1", "--samples", "2"],
     "--vary plant.m_tip=-1:0.1: the range leaves the one its FMU declares for m_tip (>= 0)"),
    (["sweep", "--vary", "plant.n_modes=1:5", "--grid", "2"],
     "--vary plant.n_modes=1:5: the range leaves the one its FMU declares for n_modes (1 to 3)"),
    (["sweep", "--vary", "plant.zeta=0.1,2", "--grid", "2"],
     "--vary plant.zeta=2: zeta = 2.0 is outside the range its FMU declares (0 to 1)"),
    (["sweep", "--vary", "plant.n_modes=1e300,2", "--grid", "2"], "does not fit an fmi2Integer"),
])
def test_nonsense_options_are_refused_before_anything_runs(built: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture,
                                                           args: list[str], expected: str) -> None:
    command, *options = args
    out = tmp_path / "out"
    start = time.perf_counter()
    status = main([command, str(_archive(built)), *options, "--out", str(out), "--no-plots"])
    elapsed = time.perf_counter() - start
    stderr = capsys.readouterr().err
    assert status == 1 and stderr.count("\n") == 1 and expected in stderr, stderr
    assert elapsed < 10 and not (out / "runs.jsonl").exists()


@pytest.mark.parametrize("setting", ["plant.m_tip=abc", "controller.law=1.5", "plant.n_modes=1e300",
                                     "plant.zeta=1.5", "plant.tau=1", "plant.theta=1", "robot.m_tip=1",
                                     "plant.m_tip=nan", "plant"])
def test_every_command_refuses_a_bad_set_with_the_same_line(built: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture,
                                                            setting: str) -> None:
    """run, study, sweep and robustness check --set with one checker: the same one line."""
    archive = str(_archive(built))
    commands = {"run": ["run", archive, "--output", str(tmp_path / "run.csv")],
                "study": ["study", archive, "--steps", "1e-3", "--out", str(tmp_path / "study")],
                "sweep": ["sweep", archive, "--vary", "plant.m_tip=0:0.1", "--samples", "2",
                          "--out", str(tmp_path / "sweep")],
                "robustness": ["robustness", archive, "--axis", "plant.m_tip=0:0.1",
                               "--out", str(tmp_path / "robustness")]}
    lines = {}
    for name, args in commands.items():
        assert main([*args, "--set", setting, "--no-plots"] if name != "run"
                    else [*args, "--set", setting]) == 1
        stderr = capsys.readouterr().err
        assert stderr.count("\n") == 1, stderr
        lines[name] = stderr.split(": error: ", 1)[-1]
    assert len(set(lines.values())) == 1 and lines["run"].startswith(f"--set {setting}"), lines


def test_unwritable_output_folder_is_refused_first(built: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    status = main(["study", str(_archive(built)), "--steps", "1e-3", "--out", str(blocker / "x")])
    assert status == 1 and f"--out {blocker / 'x'}: cannot write there" in capsys.readouterr().err


def test_real_ranges_stay_real_and_integer_ranges_draw_integers(built: Path) -> None:
    """The type of a varied parameter comes from the FMU's modelDescription: plant.m_tip is
    Real, plant.n_modes Integer; the macro step is an axis of its own."""
    config = SweepConfig(_archive(built), [parse_variation("plant.m_tip=0:1"),
                                           parse_variation("plant.n_modes=1:3"),
                                           parse_variation("step=1e-3,2e-3")],
                         samples=40, seed=3, stop_time=1.0)
    plan = plan_sweep(config)
    masses = {p["plant.m_tip"] for p in plan.points}
    assert all(isinstance(m, float) and 0 <= m <= 1 for m in masses) and len(masses) == 40
    assert {p["plant.n_modes"] for p in plan.points} == {1, 2, 3}
    assert {spec.step for spec in plan.specs} == {1e-3, 2e-3}
    grid = plan_sweep(SweepConfig(_archive(built), [parse_variation("plant.m_tip=0:1")],
                                  levels=5, stop_time=1.0))
    assert [p["plant.m_tip"] for p in grid.points] == [0.0, 0.25, 0.5, 0.75, 1.0]
    # an integer range's grid spans the integers inside it (once 0.5:3.5 gave 0 and 4)
    inner = plan_sweep(SweepConfig(_archive(built), [parse_variation("plant.n_modes=0.5:3.5")],
                                   levels=2, stop_time=1.0))
    assert [p["plant.n_modes"] for p in inner.points] == [1, 3]


def test_sweep_tables_have_the_chosen_measures_and_count_diverged_runs(built: Path,
                                                                       tmp_path: Path) -> None:
    """Example 1 with law 2 at 20 ms is bounded, at 25 ms unbounded over 5 s (the step-size
    study's boundary, tests/studies/test_study.py): one diverged run, counted and summarised."""
    done = _cli("sweep", str(_archive(built)), "--vary", "step=0.02,0.025", "--grid", "1",
                "--stop-time", "5", "--workers", "2", "--no-plots", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "results.json").read_text())
    assert result["counts"] == {"runs": 2, "bounded": 1, "diverged": 1, "failed": 0}
    header = (tmp_path / "results.csv").read_text().splitlines()[0].split(",")
    assert {"max_theta_hat", "theta_hat_trend", "max_abs_tau_applied", "diverged",
            "step"} <= set(header)
    rows = result["runs"]
    assert rows[0]["max_abs_tau_applied"] > 0 and rows[0]["max_theta_hat"] > 0
    assert result["summary"]["rms_error"]["n"] == 2  # over every run, not the bounded only
    assert "1 bounded, 1 diverged" in done.stdout


def test_limits_refuse_before_allocating() -> None:
    with pytest.raises(SetupError, match="--max-runs"):
        Limits(runs=10).check_runs(1e9, "the sweep")
    spec = RunSpec("x.ssp", "d", "jacobi", step=1e-160, stop_time=20.0, transient=5.0, bound=1.0)
    with pytest.raises(SetupError, match="--max-steps"):
        Limits().check_steps([spec])


def test_atomic_file_keeps_the_old_content_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "result.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_file(target) as stream:
        stream.write(b"half of the new")
        raise RuntimeError("killed mid-write")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["result.npz"]
    with atomic_file(target) as stream:
        stream.write(b"new")
    assert target.read_bytes() == b"new" and oct(target.stat().st_mode & 0o777) != "0o600"


def _renamed(built: Path, folder: Path) -> Path:
    """Example 1 (law 2) with its components named robot, ctrl and ref: an .ssp archive."""
    from flexcosim.system.model import System
    from flexcosim.system.ssp import read_system, write_ssp

    source = read_system(_archive(built))
    names = {"plant": "robot", "controller": "ctrl", "reference": "ref"}
    system = System("renamed")
    for name, component in source.components.items():
        system.add_component(names[name], component.fmu, component.parameters,
                             component.step_multiple)
    for c in source.connections:
        system.connect(f"{names[c.start_component]}.{c.start_variable}",
                       f"{names[c.end_component]}.{c.end_variable}")
    system.start_time, system.stop_time, system.step_size = (source.start_time, source.stop_time,
                                                             source.step_size)
    return write_ssp(system, folder / "renamed.ssp")


def test_roles_are_found_in_the_archive_and_the_runs_use_them(built: Path, tmp_path: Path) -> None:
    """Renamed components: the roles come from the FMUs' signals, and a sweep measures the
    same run as on the original names (the same RMS error to the last digit)."""
    from flexcosim.runs.setup import Roles
    from flexcosim.studies.sweep import run_sweep
    from flexcosim.system.ssp import read_system

    archive = _renamed(built, tmp_path)
    assert Roles.for_system(read_system(archive)) == Roles("robot", "ctrl", "ref")
    with pytest.raises(SetupError, match="--plant nosuch: the system has no component"):
        Roles.for_system(read_system(archive), plant="nosuch")

    def rms(path: Path, variable: str) -> float:
        config = SweepConfig(path, [parse_variation(f"{variable}=0.02,0.05")], levels=1,
                             stop_time=0.5)
        result = run_sweep(config, workers=2)
        assert [r["status"] for r in result.runs] == ["ok", "ok"]
        return [r["rms_error"] for r in result.runs]

    assert rms(archive, "robot.m_tip") == rms(_archive(built), "plant.m_tip")


def test_default_roles_keep_the_keys_of_stores_written_before_roles() -> None:
    """A run's key with the default roles is the hash of the identity the store used when only
    the controller was named: existing runs.jsonl files still resume."""
    import hashlib

    spec = RunSpec("a.ssp", "abc", "jacobi", 1e-3, 2.0, 0.5, 1.0, controller_multiple=4,
                   parameters=(("plant.m_tip", 0.05),))
    before = {"ssp_digest": "abc", "algorithm": "jacobi", "step": 1e-3, "stop_time": 2.0,
              "transient": 0.5, "bound": 1.0, "analysis_dt": 1e-3, "controller": "controller",
              "controller_multiple": 4, "parameters": [["plant.m_tip", 0.05]], "version": 1}
    text = json.dumps(before, sort_keys=True, separators=(",", ":"))
    assert spec.key == hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def test_run_measures_of_a_known_signal() -> None:
    """theta_hat = 5 + 0.01 t + a transient that dies out: drift 0.01 1/s over the final
    quarter (the least-squares slope of a line is the line's slope), max 5.2; |tau| max 3."""
    from flexcosim.runs.run import run_measures
    from flexcosim.runs.setup import Roles

    t = np.linspace(0.0, 20.0, 2001)
    data = np.zeros(len(t), dtype=[("time", float), ("controller.theta_hat", float),
                                   ("plant.tau_applied", float)])
    data["time"] = t
    data["controller.theta_hat"] = 5 + 0.01 * t + np.where(t < 5, 0.1 * np.sin(t), 0.0)
    data["plant.tau_applied"] = np.where(t < 1, -3.0, 1.0)
    measures = run_measures(data, Roles())
    assert measures["theta_hat_trend"] == pytest.approx(0.01, rel=1e-9)
    assert measures["max_theta_hat"] == pytest.approx(5.2)
    assert measures["max_abs_tau_applied"] == 3.0
    assert np.isnan(run_measures(data[["time"]], Roles())["max_theta_hat"])
