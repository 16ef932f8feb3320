"""Step-size studies, sweeps and their executors, on the real FMUs (flexcosim.studies.step_size, .sweep,
.executor).

Short stop times keep the file near a minute on two cores. The numbers asserted were measured
with these very settings (`flexcosim study` commands in the docstrings reproduce them).
"""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master.execution import Master
from flexcosim.runs.executor import WORKERS_RENEWABLE, LocalExecutor, TaskFailure
from flexcosim.runs.run import boundedness
from flexcosim.runs.setup import SetupError
from flexcosim.studies.step_size import StudyConfig, plan_study, run_study
from flexcosim.studies.sweep import SweepConfig, parse_variation, run_sweep, sample_points
from flexcosim.system.ssp import read_system

REPO_ROOT = Path(__file__).resolve().parents[2]


def _archive(built: Path, suffix: str) -> Path:
    return built / "ssp" / f"example1-{suffix}.ssp"


def _cli(*args: str, cwd: Path = REPO_ROOT, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", *args], cwd=cwd,
                          capture_output=True, text=True, **kwargs)


def _without_wall_times(data: dict) -> dict:
    for row in data["runs"] + data.get("references", []):
        row.pop("wall_time", None)
    for key in ("wall_time", "executed", "reused"):
        data.pop(key, None)
    data.get("summary", {}).pop("wall_time", None)
    return data


@pytest.mark.slow
def test_observed_order_of_gauss_seidel_is_one(built: Path) -> None:
    """Example 1, chattering-free law 2, Gauss-Seidel, 1 s, steps 0.1 ... 10 ms against a
    0.01 ms reference (the default: smallest step / 10).

    Measured (`flexcosim study build/ssp/example1-cf-atsmc.ssp --steps 1e-4 2e-4 5e-4 1e-3 2e-3
    5e-3 1e-2 --algorithms gauss-seidel --stop-time 1`): fitted order 1.023 (theta RMS), 1.046
    (dtheta), 1.019 (tip deflection): the zero-order hold of the sampled-data loop is a
    first-order error in H. Law 2 over the first second gives a clean line; law 1 (switching)
    gives 1.10 with local slopes from 0.6 to 1.7, and longer horizons mix in the sliding
    regime's chattering. Band: [0.95, 1.10]."""
    steps = [1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2]
    result = run_study(StudyConfig(_archive(built, "cf-atsmc"), steps, ["gauss-seidel"],
                                   stop_time=1.0), workers=2)
    assert [r["status"] for r in result.runs] == ["ok"] * len(steps)
    assert result.config["reference_step"] == pytest.approx(1e-5)
    # every run has an exact sample on the common 10 ms grid: no interpolation error
    assert result.config["error_grid"] == pytest.approx(1e-2)
    assert result.config["error_grid_exact"]
    for signal_name in ("theta", "dtheta", "tip_deflection"):
        order = result.order("gauss-seidel", signal_name)
        assert 0.95 <= order <= 1.10, (signal_name, order)
    errors = [r["error_theta_rms"] for r in result.runs]
    assert all(b > a for a, b in itertools.pairwise(errors))  # monotone in H
    assert 2e-5 < errors[0] < 6e-5 and 2e-3 < errors[-1] < 6e-3


def test_stability_boundary_lies_between_two_checked_steps(built: Path) -> None:
    """Example 1, chattering-free law 2, Gauss-Seidel, 5 s, steps 10 ... 30 ms: bounded up to
    20 ms, unbounded from 25 ms (max |theta - r| after the 1.25 s transient: 0.026 rad at
    20 ms, 14.3 rad at 25 ms, far on either side of the 1 rad bound). The two neighbours are
    checked directly with plain Master runs, outside the study machinery."""
    archive = _archive(built, "cf-atsmc")
    steps = [1e-2, 1.5e-2, 2e-2, 2.5e-2, 3e-2]
    result = run_study(StudyConfig(archive, steps, ["gauss-seidel"], stop_time=5.0), workers=2)
    boundary = result.boundary("gauss-seidel")
    assert boundary["largest_bounded_step"] == pytest.approx(2e-2)
    assert boundary["smallest_unbounded_step"] == pytest.approx(2.5e-2)
    assert boundary["monotone"]
    failed = [r for r in result.runs if r["status"] != "ok"]
    assert [r["step"] for r in failed] == pytest.approx([2.5e-2, 3e-2])
    assert all(r["failure"] == "unbounded" and "exceeds the bound" in r["message"] for r in failed)

    def max_error_after_transient(step: float) -> float:
        run = Master(read_system(archive), step_size=step, algorithm="gauss-seidel",
                     record=["plant.theta", "reference.r"]).run(stop_time=5.0)
        assert run.error is None
        t = run.data["time"]
        return float(np.max(np.abs(run.data["plant.theta"] - run.data["reference.r"])[t >= 1.25]))

    stable, unstable = max_error_after_transient(2e-2), max_error_after_transient(2.5e-2)
    assert stable < 0.1 and unstable > 5.0  # clear on either side of the 1 rad bound


def test_fixed_controller_step_exposes_the_plant_integrator_order(built: Path) -> None:
    """With the controller's sample time held at 4 ms (--controller-steps 4e-3), refining H
    refines only the plant's RK4 integration: measured order 4.00 (theta RMS, 2 s)."""
    result = run_study(StudyConfig(_archive(built, "cf-atsmc"), [1e-3, 2e-3], ["gauss-seidel"],
                                   controller_steps=[4e-3], stop_time=2.0), workers=2)
    assert [r["controller_step"] for r in result.runs] == pytest.approx([4e-3, 4e-3])
    assert 3.7 <= result.order("gauss-seidel", controller_step=4e-3) <= 4.3


def test_controller_step_must_be_a_multiple_of_the_macro_step(built: Path, tmp_path: Path
                                                              ) -> None:
    """Refused in one line, and the default output folder (results/study-...) is not left
    behind in the working directory."""
    with pytest.raises(SetupError, match="not an integer multiple"):
        plan_study(StudyConfig(_archive(built, "cf-atsmc"), [1e-3, 2e-3], controller_steps=[3e-3]))
    done = _cli("study", str(_archive(built, "cf-atsmc")), "--steps", "1e-3", "2e-3",
                "--controller-steps", "3e-3", "--stop-time", "1", "--no-plots", cwd=tmp_path)
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1 and "not an integer multiple" in done.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_killed_study_resumes_with_only_the_missing_runs(built: Path, tmp_path: Path) -> None:
    out = tmp_path / "study"
    args = ["study", str(_archive(built, "cf-atsmc")), "--steps", "5e-4", "6.25e-4", "8e-4",
            "1e-3", "--stop-time", "4", "--reference-step", "2.5e-4", "--workers", "1",
            "--out", str(out), "--no-plots"]
    total = 2 * 4 + 1
    journal = out / "runs.jsonl"
    process = subprocess.Popen([sys.executable, "-m", "flexcosim", *args], cwd=REPO_ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and process.poll() is None:
            if journal.is_file() and journal.read_text().count("\n") >= 2:
                break
            time.sleep(0.02)
        assert process.poll() is None, "the study ended before it could be killed"
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)  # the study and its worker, mid-run
        process.wait()
    keys_before = {json.loads(line)["key"] for line in journal.read_text().splitlines() if line}
    assert 2 <= len(keys_before) < total

    done = _cli(*args, timeout=120)
    assert done.returncode == 0, done.stderr
    executed, reused = map(int, re.search(r"(\d+) runs executed, (\d+) reused", done.stdout).groups())
    assert (executed, reused) == (total - len(keys_before), len(keys_before))
    lines = [json.loads(line) for line in journal.read_text().splitlines() if line]
    assert len(lines) == total and len({line["key"] for line in lines}) == total
    results = json.loads((out / "results.json").read_text())
    assert all(r["status"] == "ok" for r in results["runs"] if r["algorithm"] == "gauss-seidel")

    again = _cli(*args, timeout=60)
    assert f"0 runs executed, {total} reused" in again.stdout


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_pool_results_to_the_last_digit(built: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    from flexcosim.runs.executor import DaskExecutor

    config = StudyConfig(_archive(built, "cf-atsmc"), [2e-3, 5e-3, 1e-2], stop_time=1.0,
                         reference_step=1e-3)
    with LocalExecutor(2) as pool:
        local = run_study(config, executor=pool)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with DaskExecutor(cluster) as dask_executor:
            assert dask_executor.ships_shared  # the archive travels with the work
            remote = run_study(config, executor=dask_executor)
    assert remote.executed == local.executed == 7
    assert json.dumps(_without_wall_times(remote.to_json()), sort_keys=True) == \
        json.dumps(_without_wall_times(local.to_json()), sort_keys=True)
    assert any(r["status"] != "ok" for r in local.runs)  # Jacobi at 5 and 10 ms: failures match


def test_failing_run_is_recorded_and_the_sweep_goes_on(built: Path, tmp_path: Path) -> None:
    """A real FMU error in one run of two: the plant refuses max_internal_step = 1 at
    initialisation (RK4 would be unstable; a rule across parameters, not a declared range)."""
    done = _cli("sweep", str(_archive(built, "cf-atsmc")), "--vary",
                "plant.max_internal_step=1,0.002", "--grid", "1", "--stop-time", "1",
                "--workers", "2", "--out", str(tmp_path), "--no-plots", timeout=120)
    assert done.returncode == 0, done.stderr
    rows = json.loads((tmp_path / "results.json").read_text())["runs"]
    assert [r["status"] for r in rows] == ["failed", "ok"]
    assert rows[0]["failure"] == "fmu" and "max_internal_step" in rows[0]["message"]
    assert "sample 0 (plant.max_internal_step = 1) failed" in done.stdout


def _crash_on_two(task: int, shared: object) -> int:
    if task == 2:
        os._exit(3)  # a worker killed by its task, as a crashing FMU binary would
    if task == 4:
        raise ValueError("bad task")
    return task * 10


@pytest.mark.slow
def test_local_executor_survives_a_crashing_worker() -> None:
    with LocalExecutor(2) as executor:
        outcomes = dict(executor.map(_crash_on_two, [0, 1, 2, 3, 4]))
    assert [outcomes[i] for i in (0, 1, 3)] == [0, 10, 30]
    assert isinstance(outcomes[2], TaskFailure) and "died" in outcomes[2].message
    assert isinstance(outcomes[4], TaskFailure) and "bad task" in outcomes[4].message


def _worker_pid(task: int, shared: object) -> int:
    return os.getpid()


def test_max_tasks_per_worker_gives_each_task_a_fresh_process_or_is_refused_before_3_11() -> None:
    """ProcessPoolExecutor's max_tasks_per_child is Python 3.11's: with it, one task per
    worker runs every task in a process of its own; without it (3.10) the option is refused
    in one line, and a crashed task's isolated pool still works (the test above)."""
    if not WORKERS_RENEWABLE:
        with pytest.raises(ValueError, match=r"max_tasks_per_worker=1: needs Python 3\.11"):
            LocalExecutor(1, max_tasks_per_worker=1)
        return
    with LocalExecutor(1, max_tasks_per_worker=1) as executor:
        pids = dict(executor.map(_worker_pid, [0, 1, 2]))
    assert len(set(pids.values())) == 3 and os.getpid() not in pids.values()


@pytest.mark.slow
def test_monte_carlo_sweep_is_reproducible_from_its_seed(built: Path) -> None:
    def config(seed: int) -> SweepConfig:
        return SweepConfig(_archive(built, "cf-atsmc"), [parse_variation("plant.m_tip=0:0.1")],
                           samples=4, seed=seed, stop_time=2.0)

    assert sample_points(config(7)) == sample_points(config(7)) != sample_points(config(8))
    first = run_sweep(config(7), workers=2)
    second = run_sweep(config(7), workers=2)
    masses = [r["plant.m_tip"] for r in first.runs]
    assert len(set(masses)) == 4 and all(0.0 <= m <= 0.1 for m in masses)
    assert first.converged_share == 1.0
    stats = first.summary["rms_error"]
    assert stats["n"] == 4 and stats["min"] <= stats["mean"] <= stats["max"] and stats["std"] > 0
    assert json.dumps(_without_wall_times(first.to_json()), sort_keys=True) == \
        json.dumps(_without_wall_times(second.to_json()), sort_keys=True)
    assert first.summary["wall_time"]["n"] == 4


def test_boundedness_definition() -> None:
    t = np.linspace(0.0, 2.0, 201)
    data = np.zeros(len(t), dtype=[("time", float), ("plant.theta", float), ("reference.r", float)])
    data["time"] = t
    data["plant.theta"] = np.where(t < 0.5, 3.0, 0.2)  # a large error inside the transient only
    assert boundedness(data, transient=0.5, bound=1.0) == (True, pytest.approx(0.2))
    data["plant.theta"][-1] = np.nan
    assert boundedness(data, transient=0.5, bound=1.0)[0] is False
