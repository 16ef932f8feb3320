"""Batches from a plain script (no ``if __name__ == "__main__":``): the workers never run the
script again, and a batch whose every run died in its worker raises instead of returning."""

from __future__ import annotations

import operator
import subprocess
import sys
from pathlib import Path

import pytest

from flexcosim.runs.batch import WorkersDiedError, execute
from flexcosim.runs.executor import LocalExecutor
from flexcosim.runs.run import RunSpec
from flexcosim.runs.store import RunStore

SCRIPT = """
import flexcosim
print("the script runs")
study = flexcosim.study("{archive}", steps=[0.004, 0.002], algorithms=["jacobi"],
                        stop_time=0.5, workers=2)
print([run.get("failure") for run in study.runs])
"""


def test_a_plain_script_runs_its_study_on_worker_processes(built: Path, tmp_path: Path) -> None:
    script = tmp_path / "plain.py"
    script.write_text(SCRIPT.format(archive=built / "ssp" / "native" / "example1-ladrc.ssp"))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines.count("the script runs") == 1  # not again in a worker
    assert lines[-1] == "[None, None]"


def test_a_batch_whose_every_run_died_raises(built: Path, tmp_path: Path) -> None:
    """A task that raises in the worker (operator.truediv of a spec) for every run: one line
    naming the count and the first reason, and the records kept for the next call."""
    specs = [RunSpec(ssp=str(built / "ssp" / "native" / "example1-ladrc.ssp"), ssp_digest="x",
                     algorithm="jacobi", step=h, stop_time=0.1, transient=0.0, bound=1.0)
             for h in (1e-3, 2e-3)]
    store = RunStore(tmp_path / "out")
    with LocalExecutor(workers=1) as executor, pytest.raises(WorkersDiedError) as died:
        execute(specs, store, executor=executor, task=operator.truediv)
    assert str(died.value).startswith("all 2 runs failed in their worker processes, nothing "
                                      "was computed (the first: TypeError: unsupported operand")
    assert (tmp_path / "out" / "runs.jsonl").read_text().count("\n") == 2
