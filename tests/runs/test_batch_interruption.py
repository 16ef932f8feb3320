"""Large batches under SIGINT and SIGTERM: they exit, every time, within a bounded wait.

A batch of thousands of short runs spends most of its time in the executor's wait for the
next finished run; a signal that raised there could leave a futures lock held and the
process hanging (flexcosim.runs.interruption). Real ``flexcosim`` subprocesses, real worker
processes and FMUs, real signals, several times each; a batch that does not exit fails the
test by its timeout instead of hanging it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexcosim.runs.interruption import Interrupted, check, interruptible

REPO_ROOT = Path(__file__).resolve().parents[2]

#: How long an interrupted batch may take to exit [s] (stopping two workers takes < 1 s).
EXIT_WITHIN = 30


def _finished(journal: Path) -> int:
    """Complete lines of a journal being written (the last one may be half written)."""
    return journal.read_text().count("\n") if journal.is_file() else 0


def _records(journal: Path) -> list[dict]:
    """Every line of a journal no longer written: each must be a whole record."""
    if not journal.is_file():
        return []
    return [json.loads(line) for line in journal.read_text().splitlines() if line.strip()]


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "flexcosim", *args], cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _interrupt_when_running(process: subprocess.Popen, journal: Path, signum: int,
                            runs_before: int) -> tuple[int, str]:
    """Send ``signum`` once ``runs_before`` runs are stored; (exit status, stderr)."""
    deadline = time.monotonic() + 120
    try:
        while _finished(journal) < runs_before:
            assert process.poll() is None, "the batch ended before it could be interrupted"
            assert time.monotonic() < deadline, "the batch did not start"
            time.sleep(0.02)
        if signum == signal.SIGINT:
            os.killpg(process.pid, signum)  # Ctrl-C: the whole foreground group
        else:
            os.kill(process.pid, signum)
        _, stderr = process.communicate(timeout=EXIT_WITHIN)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return process.returncode, stderr


def _archive(built: Path) -> Path:
    """The native archive where the build has one (its runs of 10 ms take milliseconds, so
    the parent spends its time waiting for the next one), else the pythonfmu one."""
    native = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    return native if native.is_file() else built / "ssp" / "example1-cf-atsmc.ssp"


def _sweep(archive: Path, out: Path) -> list[str]:
    """A sweep of 8,000 runs of 10 ms: the executor mostly waits for the next one."""
    return ["sweep", str(archive), "--vary", "plant.m_tip=0.05:0.15", "--samples", "8000",
            "--stop-time", "0.01", "--transient", "0", "--workers", "2", "--out", str(out),
            "--no-plots"]


@pytest.mark.parametrize(("signum", "status", "runs_before"),
                         [(signal.SIGINT, 130, 3), (signal.SIGTERM, 143, 10)])
def test_a_large_sweep_exits_on_a_signal_and_keeps_its_runs(built: Path, tmp_path: Path,
                                                            signum: int, status: int,
                                                            runs_before: int) -> None:
    out = tmp_path / "sweep"
    archive = _archive(built)
    returncode, stderr = _interrupt_when_running(_start(_sweep(archive, out)),
                                                 out / "runs.jsonl", signum, runs_before)
    assert returncode == status, stderr
    assert stderr.count("\n") == 1, stderr
    assert f"interrupted by {signal.Signals(signum).name}" in stderr
    assert "the same command resumes" in stderr and "Traceback" not in stderr
    kept = _records(out / "runs.jsonl")
    assert runs_before <= len(kept) < 8000
    assert len({r["key"] for r in kept}) == len(kept)  # whole lines, each run once
    assert f"{len(kept)} finished runs are kept" in stderr


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130)])
def test_a_map_with_a_long_axis_exits_on_a_signal(built: Path, tmp_path: Path, signum: int,
                                                  status: int) -> None:
    out = tmp_path / "map"
    archive = _archive(built)
    process = _start(["robustness", str(archive), "--axis", "plant.m_tip=0.01:0.2:9000",
                      "--stop-time", "0.01", "--workers", "2", "--out", str(out), "--no-plots"])
    returncode, stderr = _interrupt_when_running(process, out / "runs.jsonl", signum, 3)
    assert returncode == status, stderr
    assert stderr.count("\n") == 1 and "the same command resumes" in stderr, stderr


def test_the_handler_only_sets_a_flag_that_the_loop_raises() -> None:
    """The signal does not raise where it lands (inside a wait, a lock may be held); the
    next check raises it, with the exit status of the signal."""
    reached = False
    with pytest.raises(Interrupted) as caught:
        with interruptible():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler has run by now, and raised nothing here
            reached = True
            check()
    assert reached and caught.value.exit_status == 143
    with interruptible():  # a fresh block starts without the old signal
        check()
