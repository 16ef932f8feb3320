"""``flexcosim run --real-time [FACTOR]`` in real subprocesses: a 5 s run paced to the wall
clock takes 5 s (the process measured by the test, and the achieved factor it prints, within
2 %), and its summary prints the factor, the overruns and the jitter of the step starts
(docs/cosimulation.md#real-time-pacing). The step is 10 ms, which a loaded machine keeps up with."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
ARCHIVE = "example1-ladrc.ssp"
PACING = re.compile(r"; real time x1: achieved x([0-9.]+), (\d+) overruns of 500 steps, jitter of "
                    r"step starts p50 [0-9.e+-]+ ms, p99 [0-9.e+-]+ ms, max [0-9.e+-]+ ms$")


def run(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", *arguments], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)


def test_real_time_1_takes_the_simulated_time_and_prints_its_figures(built: Path,
                                                                     tmp_path: Path) -> None:
    started = time.perf_counter()
    completed = run(str(built / "ssp" / ARCHIVE), "--stop-time", "5", "--step", "0.01",
                    "--real-time", "--output", str(tmp_path / "paced.csv"))
    wall = time.perf_counter() - started
    assert completed.returncode == 0, completed.stderr
    found = PACING.search(completed.stdout.strip())
    assert found, completed.stdout
    achieved, overruns = float(found.group(1)), int(found.group(2))
    assert abs(achieved - 1.0) <= 0.02
    assert wall >= 5.0 * (1 - 0.02)  # the paced span alone; start-up comes on top
    if overruns:  # a loaded machine: said after the run, in one line
        [warning] = completed.stderr.splitlines()
        assert warning.startswith("flexcosim run: warning: the machine did not keep up with "
                                  f"--real-time 1: {overruns} of 500 steps started late")
    else:
        assert completed.stderr == ""


@pytest.mark.parametrize("options, message", [
    (["--real-time", "0"], "--real-time 0.0: give a positive factor (1 = real time, 2 = twice "
                           "as fast)"),
    (["--real-time", "--core", "compiled"],
     "--real-time 1: the compiled stepping core cannot be paced (it tells no observer); use "
     "--core auto or python"),
])
def test_real_time_refusals_are_one_line(built: Path, tmp_path: Path, options: list[str],
                                         message: str) -> None:
    output = tmp_path / "never.csv"
    completed = run(str(built / "ssp" / ARCHIVE), "--stop-time", "1", *options, "--output",
                    str(output))
    assert completed.returncode == 1
    assert completed.stderr.splitlines() == [f"flexcosim run: error: {message}"]
    assert not output.exists()
