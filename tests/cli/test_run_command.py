"""``flexcosim run`` under interruption and bad options: real subprocesses on the built archive.

One test per finding: signals end a run with its rows written and the conventional exit
status; every option is checked before anything runs, with one line naming the option; the
summary says what really happened; the FMUs' messages stay out of the terminal unless asked.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexcosim.master.compiled_core import available, unavailable_reason
from flexcosim.master.result_files import read_csv

REPO_ROOT = Path(__file__).resolve().parents[2]
ARCHIVE = "example1-cf-atsmc.ssp"


@pytest.fixture(scope="module")
def archive(built: Path) -> Path:
    return built / "ssp" / ARCHIVE


def command(archive: Path, *options: str) -> list[str]:
    return [sys.executable, "-m", "flexcosim", "run", str(archive), *options]


def run(archive: Path, *options: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(command(archive, *options), cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=timeout)


def one_line_error(completed: subprocess.CompletedProcess) -> str:
    assert completed.returncode == 1, (completed.returncode, completed.stderr)
    lines = completed.stderr.splitlines()
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith("flexcosim run: error: "), lines[0]
    return lines[0]


# -- interruption ----------------------------------------------------------------------------

@pytest.mark.parametrize("core", ["python", "compiled"])
@pytest.mark.parametrize("signal_number, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_ends_the_run_with_its_rows_written(archive: Path, tmp_path: Path,
                                                   signal_number: int, status: int, core: str) -> None:
    """A 1000 s run, signalled after 6 s (loading takes about 2): never an FMU failure. The
    compiled core honours the signal between chunks of steps."""
    if core == "compiled" and not available():
        pytest.skip(unavailable_reason())
    output = tmp_path / "interrupted.csv"
    process = subprocess.Popen(command(archive, "--stop-time", "1000", "--output", str(output),
                                       "--core", core),
                               cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    time.sleep(6.0)
    process.send_signal(signal_number)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == status, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    match = re.fullmatch(r"flexcosim run: interrupted at t = ([0-9.e+-]+) s \(the (\d+) rows "
                         r"recorded up to then are in (.+)\)", lines[0])
    assert match, lines[0]
    rows = read_csv(output)
    assert len(rows) == int(match.group(2)) > 1
    assert rows["time"][-1] == pytest.approx(float(match.group(1)), rel=1e-8)
    assert f"{len(rows) - 1} of 1000000 steps" in stdout


# -- everything checked before anything runs ---------------------------------------------------

def test_unwritable_output_is_refused_before_running(archive: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    output = blocker / "out.csv"
    line = one_line_error(run(archive, "--output", str(output)))
    assert f"--output {output}: cannot create a file in {blocker}" in line


def test_a_bad_set_is_reported_as_the_bad_set(archive: Path, tmp_path: Path) -> None:
    """The run fails at initialisation (tau_min must stay below tau_max, a rule across two
    parameters that no declared range holds): that error, with the CSV of the (zero) steps
    written, and a summary saying 0 steps were done."""
    output = tmp_path / "out.csv"
    completed = run(archive, "--set", "plant.tau_min=20", "--output", str(output))
    line = one_line_error(completed)
    assert line.startswith("flexcosim run: error: plant: ") and "tau_min < tau_max" in line, line
    assert "0 of 20000 steps" in completed.stdout
    assert output.exists()


@pytest.mark.parametrize("options, words", [
    (["--step", "1e-300"], ["--step 1e-300", "2e+301 steps", "--max-steps"]),
    (["--step", "1e-160"], ["--step 1e-160", "2e+161 steps", "--max-steps"]),
    (["--step", "1e-4", "--stop-time", "0.5", "--max-steps", "1000"],
     ["5e+03 steps of 0.0001 s to 0.5 s, more than the limit of 1e+03"]),
    (["--max-steps", "nan"], ["--max-steps nan: must be a number of steps >= 1"]),
    (["--step", "-1"], ["--step -1.0", "step size -1.0 must be a positive number"]),
    (["--stop-time", "nan"], ["--stop-time nan", "must be a finite time after the start time"]),
    (["--output-interval", "0"], ["--output-interval 0.0 is not an integer multiple (>= 1) of "
                                  "0.001 s: give a positive multiple of the step"]),
    (["--output-interval", "0.0015"], ["--output-interval 0.0015 is not an integer multiple"]),
    (["--set", "plant.m_tip=abc"], ["--set plant.m_tip=abc: plant.m_tip is Real in the FMU, and 'abc' is "
                                     "not a number"]),
    (["--set", "controller.law=1.5"], ["--set controller.law=1.5: controller.law is Integer in the "
                                       "FMU, and '1.5' is not an integer"]),
    (["--set", "plant.nope=1"], ["--set plant.nope=1: FlexibleLinkPlant.fmu has no variable 'nope'"]),
    (["--set", "plant.theta=1"], ["--set plant.theta=1: plant.theta has causality 'output'"]),
    (["--set", "plant.tau=1"], ["--set plant.tau=1: plant.tau is driven by the connection "
                                "controller.u -> plant.tau"]),
    (["--set", "plant"], ["--set plant: expected component.variable=value"]),
    # below the spacing of doubles at the run's end a step cannot advance the time (the native
    # controller once answered 1e-200 with u = nan and fmi2OK)
    (["--adaptive", "--initial-step", "1e-200"], [
        "--initial-step 1e-200: below 7.11e-15 s, the shortest step that advances the time at "
        "the run's end t = 20 s (a step or its half for the error estimate: the FMUs refuse a "
        "step that does not advance their time)"]),
    (["--adaptive", "--stop-time", "100", "--min-step", "1e-15"], [
        "--min-step 1e-15: below 2.84e-14 s, the shortest step that advances the time at the "
        "run's end t = 100 s"]),
    # before, 1e300 reached the FMU through ctypes.c_int as 0 ("n_modes = 0 is out of range")
    (["--set", "plant.n_modes=1e300"], ["--set plant.n_modes=1e300: plant.n_modes is Integer in "
                                        "the FMU, and 1e+300 does not fit an fmi2Integer"]),
    (["--set", "plant.n_modes=7"], ["--set plant.n_modes=7: n_modes = 7 is outside the range its "
                                    "FMU declares (1 to 3)"]),
    (["--set", "plant.J_hub=-1"], ["--set plant.J_hub=-1: J_hub = -1.0 is outside the range its "
                                   "FMU declares (> 0)"]),
    (["--set", "plant.zeta=1.5"], ["--set plant.zeta=1.5: zeta = 1.5 is outside the range its FMU "
                                   "declares (0 to 1)"]),
])
def test_bad_option_is_one_line_naming_it(archive: Path, tmp_path: Path, options: list[str],
                                          words: list[str]) -> None:
    output = tmp_path / "out.csv"
    line = one_line_error(run(archive, *options, "--output", str(output), timeout=60))
    for word in words:
        assert word in line, line
    assert not output.exists()


def test_max_steps_raises_the_limit(archive: Path, tmp_path: Path) -> None:
    output = tmp_path / "out.csv"
    completed = run(archive, "--step", "1e-4", "--stop-time", "0.5", "--max-steps", "5000",
                    "--output", str(output))
    assert completed.returncode == 0, completed.stderr
    assert len(read_csv(output)) == 5001


# -- messages that say what happened ----------------------------------------------------------

def test_summary_mentions_the_shortened_last_step(archive: Path, tmp_path: Path) -> None:
    output = tmp_path / "out.csv"
    completed = run(archive, "--stop-time", "1.0025", "--output", str(output))
    assert completed.returncode == 0, completed.stderr
    assert (f"{output}: 1004 rows, 1003 steps of 0.001 s, the last shortened to 0.0005 s "
            "(gauss-seidel)") in completed.stdout


def test_fmu_messages_go_to_the_log_unless_asked(archive: Path, tmp_path: Path) -> None:
    """The FMU's own error print stays off the terminal by default (the one error line
    carries it); --log FILE keeps every message; --verbose shows them."""
    bad = ["--set", "plant.tau_min=20"]
    quiet = run(archive, *bad, "--output", str(tmp_path / "a.csv"))
    line = one_line_error(quiet)
    log = tmp_path / "fmus.log"
    logged = run(archive, *bad, "--output", str(tmp_path / "b.csv"), "--log", str(log))
    assert logged.stderr.splitlines() == [line.replace("a.csv", "b.csv")]
    assert "plant: " in log.read_text() and "tau_min" in log.read_text()
    verbose = run(archive, *bad, "--output", str(tmp_path / "c.csv"), "-v")
    assert verbose.returncode == 1
    assert len(verbose.stderr.splitlines()) > 1 and "plant: " in verbose.stderr



def test_unwritable_cache_folder_is_not_fatal(archive: Path, tmp_path: Path) -> None:
    """A read-only cache folder ($HOME or a mount; here a path under a file, which fails as
    root too): the run uses a private folder under the temporary one (with that unwritable
    too, one line: tests/system/test_ssp.py)."""
    import os

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "FLEXCOSIM_CACHE_DIR": str(blocker / "cache"), "TMPDIR": str(tmp_path / "tmp")}
    options = ["--stop-time", "0.05", "--output", str(tmp_path / "out.csv")]
    done = subprocess.run(command(archive, *options), cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert len(read_csv(tmp_path / "out.csv")) == 51
    assert (tmp_path / "tmp" / f"flexcosim-{os.getuid()}" / "ssp").is_dir()


@pytest.mark.parametrize("version, call", [("", "fmi2DoStep"), ("fmi3", "fmi3DoStep")])
@pytest.mark.parametrize("adaptive", [False, True])
def test_a_native_fmus_failure_is_one_line_naming_its_fmi_call(built: Path, tmp_path: Path,
                                                               version: str, call: str,
                                                               adaptive: bool) -> None:
    """A native FMU's step that fails (a torque of 1e300 makes its state NaN): our one line,
    naming the call of the FMU's FMI version; the FMU's own line went to the logger (--log
    keeps it), never beside ours on the terminal, and the API prints nothing."""
    archive = built / "ssp" / "native" / version / "example1-atsmc.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    options = ["--set", "plant.tau_ext=1e300", "--stop-time", "0.1", *(["--adaptive"] * adaptive)]
    log = tmp_path / "fmus.log"
    for extra in ([], ["--log", str(log)]):
        line = one_line_error(run(archive, *options, "--output", str(tmp_path / "r.csv"), *extra))
        assert f"plant: {call} failed at t = 0 s: " in line and "state is not finite" in line, line
    assert "step from t = 0.0 s failed" in log.read_text()
    script = (f"from flexcosim import api\nresult = api.run({str(archive)!r}, output="
              f"{str(tmp_path / 'api.csv')!r}, stop_time=0.1, adaptive={adaptive}, "
              f"set=['plant.tau_ext=1e300'])\nassert '{call} failed' in result.error, result\n")
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert (done.returncode, done.stdout, done.stderr) == (0, "", "")
