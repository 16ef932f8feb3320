"""Bad options of ``flexcosim stability``, ``study``, ``sweep`` and ``robustness`` found by
trying them as a hostile user would: each refused in one line naming the option, within a
few seconds (never a hang or a grid built first), before anything is written
(docs/commands.md)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


def flexcosim(*arguments: str, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", *arguments], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def refusal(completed: subprocess.CompletedProcess, command: str) -> str:
    """The one line of a refusal, status 1."""
    assert completed.returncode == 1, (completed.returncode, completed.stdout, completed.stderr)
    lines = completed.stderr.splitlines()
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith(f"flexcosim {command}: error: "), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def ladrc(built: Path) -> Path:
    return built / "ssp" / "native" / "example1-ladrc.ssp"


@pytest.mark.parametrize("options, words", [
    (["--steps", "1e6"], ["--steps 1e+06: 5e+08 RK4 substeps", "give steps up to 200 s"]),
    (["--steps", "0.001", "--controller-multiples", "1000000000"],
     ["--controller-multiples 1000000000: must be an integer from 1 to 100000"]),
    (["--steps", "0.001", "--theta-op", "inf"], ["--theta-op inf: must be a finite angle"]),
    (["--steps", "0.001", "--theta-op", "nan"], ["--theta-op nan: must be a finite angle"]),
    (["--steps", "0.001", "--extrapolate-at", "nan"],
     ["--extrapolate-at nan: must be a number from 0 to 1"]),
    (["--steps", "0.001", "--measure", "--growth-time=-1"],
     ["--growth-time -1: must be a finite number > 0"]),
    (["--steps", "0.001", "--measure", "--growth-time", "1e9"],
     ["--growth-time 1e+09: the perturbation runs make 4e+12 macro steps"]),
])
def test_stability_options_are_refused_before_anything_runs(ladrc: Path, tmp_path: Path,
                                                            options: list[str],
                                                            words: list[str]) -> None:
    line = refusal(flexcosim("stability", str(ladrc), *options, cwd=tmp_path), "stability")
    for word in words:
        assert word in line, line
    assert list(tmp_path.iterdir()) == []  # not even the default results/ folder


@pytest.mark.parametrize("options, words", [
    (["--axis", "plant.m_tip=0:0.2:1000000000"],
     ["the grid of the axes makes 1e+09 runs, more than the limit 10000"]),
    (["--axis", "plant.m_tip=0:0.2:1000000", "--axis", "plant.theta0=0:1:3"],
     ["the grid of the axes makes 1e+06 runs, more than the limit 10000"]),
    (["--axis", "plant.m_tip=0:0.2:3", "--axis", "plant.theta0=0:1:3", "--combined",
      "1000000000"], ["the grid of the axes and --combined makes 1e+09 runs"]),
])
def test_robustness_counts_its_runs_before_building_a_grid(built: Path, tmp_path: Path,
                                                           options: list[str],
                                                           words: list[str]) -> None:
    """Refused in seconds (before, a grid of 1e9 points took 7.45 GiB and was killed)."""
    archive = built / "ssp" / "native" / "example1-atsmc.ssp"
    line = refusal(flexcosim("robustness", str(archive), *options, "--out", "map", cwd=tmp_path,
                             timeout=30), "robustness")
    for word in words:
        assert word in line, line
    assert list(tmp_path.iterdir()) == []
