"""The rule of the outside hosts (tests/helpers/outside_hosts.py): a run given a host fails when
the program does not run or a test needing it is skipped; without the host its tests skip with
the reason. Each case is a real pytest session in a child process, with the plugin alone
(``-p outside_hosts``) over a small test file, or with the project's conftest over
tests/hosts/test_omsimulator.py and a bogus program path.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HELPERS = Path(__file__).resolve().parents[1] / "helpers"
REPO_ROOT = HELPERS.parents[1]

NEEDS_FMUSIM = '''
import pytest
from outside_hosts import host_program

@pytest.mark.host("fmusim")
def test_runs_it():
    assert host_program("fmusim")

@pytest.mark.host("fmusim")
def test_skips_for_another_reason():
    host_program("fmusim")
    if {skip!r}:
        pytest.skip("no archive of this kind")
'''


def _session(folder: Path, fmusim: str | None, skip: bool) -> subprocess.CompletedProcess[str]:
    (folder / "test_needs_fmusim.py").write_text(NEEDS_FMUSIM.format(skip=skip))
    env = {k: v for k, v in os.environ.items() if k not in ("FLEXCOSIM_FMUSIM", "PYTEST_ADDOPTS")}
    env["PYTHONPATH"] = str(HELPERS)
    if fmusim is not None:
        env["FLEXCOSIM_FMUSIM"] = fmusim
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-ra", "-p", "outside_hosts",
                           "-p", "no:cacheprovider", "--rootdir", str(folder), str(folder)],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=120)


def _error_lines(done: subprocess.CompletedProcess[str]) -> list[str]:
    return [line for line in done.stdout.splitlines() if line.startswith("error: outside host")]


def test_without_the_host_its_tests_skip_and_say_why(tmp_path: Path) -> None:
    done = _session(tmp_path, None, skip=False)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 skipped" in done.stdout
    assert "FLEXCOSIM_FMUSIM is not set" in done.stdout      # in the -ra summary
    assert _error_lines(done) == []


def test_a_given_host_that_runs_and_is_used_passes(tmp_path: Path) -> None:
    done = _session(tmp_path, sys.executable, skip=False)   # answers --version with status 0
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 passed" in done.stdout and _error_lines(done) == []


def test_a_given_host_whose_test_is_skipped_fails_the_session(tmp_path: Path) -> None:
    done = _session(tmp_path, sys.executable, skip=True)
    assert done.returncode == 1, done.stdout + done.stderr
    assert _error_lines(done) == [
        "error: outside host fmusim: FLEXCOSIM_FMUSIM was given but "
        "test_needs_fmusim.py::test_skips_for_another_reason was skipped (no archive of this kind)"]


def test_a_given_host_that_does_not_run_fails_the_session(tmp_path: Path) -> None:
    bogus = tmp_path / "no-such-folder" / "fmusim"
    done = _session(tmp_path, str(bogus), skip=False)
    assert done.returncode == 1, done.stdout + done.stderr
    [line] = _error_lines(done)
    assert line.startswith(f"error: outside host fmusim: FLEXCOSIM_FMUSIM={bogus} does not run: ")
    assert "No such file or directory" in line


@pytest.mark.parametrize("program", ["/no/such/OMSimulator", "/bin/false"])
def test_the_project_run_fails_with_a_bogus_omsimulator(tmp_path: Path, program: str) -> None:
    """The project's own conftest and OMSimulator tests: a path that does not exist, a program
    that exits 1 (``/bin/false``); found when the tests are collected, before any runs."""
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    env["FLEXCOSIM_OMSIMULATOR"] = program
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "--collect-only", "tests/hosts/test_omsimulator.py"],
                          cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    [line] = _error_lines(done)
    assert line.startswith(f"error: outside host omsimulator: FLEXCOSIM_OMSIMULATOR={program} "
                           "does not run: ")
