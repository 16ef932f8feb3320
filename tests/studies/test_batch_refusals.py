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


# -- study and sweep: refused before anything runs, and never a verdict without a run ------------

@pytest.mark.parametrize("archive, words", [
    ("example1-ladrc.ssp", ["--input-derivatives: no component with inputs declares "
                            "canInterpolateInputs", "use the native build"]),
    ("native/fmi3/example1-ladrc.ssp", ["--input-derivatives: reference, controller, plant are "
                                        "FMI 3.0"]),
])
def test_study_input_derivatives_are_checked_before_running(built: Path, tmp_path: Path,
                                                            archive: str,
                                                            words: list[str]) -> None:
    """Before, every run failed at set-up, the study exited 0 with the verdict "not bounded
    already at 0.001 s"; now one line, status 1, and no default results/ folder."""
    line = refusal(flexcosim("study", str(built / "ssp" / archive), "--steps", "0.001", "0.002",
                             "--input-derivatives", "--stop-time", "0.5", "--no-plots",
                             cwd=tmp_path), "study")
    for word in words:
        assert word in line, line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("options, words", [
    (["--input-derivatives"], ["--input-derivatives with --controller-steps 0.004: the controller "
                               "would step every 4 macro steps of 0.001 s"]),
    (["--extrapolation", "0", "1"], ["--extrapolation 1 with --controller-steps 0.004"]),
])
def test_study_multi_rate_options_are_checked_before_running(ladrc: Path, tmp_path: Path,
                                                            options: list[str],
                                                            words: list[str]) -> None:
    """Input derivatives and extrapolation need single-rate runs: before, every multi-rate
    run failed at set-up."""
    line = refusal(flexcosim("study", str(ladrc), "--steps", "0.001", "0.002", "--controller-steps",
                             "0.004", *options, "--stop-time", "0.5", cwd=tmp_path), "study")
    for word in words:
        assert word in line, line
    assert list(tmp_path.iterdir()) == []


def test_a_refused_study_or_sweep_leaves_no_default_folder(ladrc: Path, tmp_path: Path) -> None:
    """The default output folder (results/study-<name>) is created only once runs start."""
    for command in (["study", str(ladrc), "--steps", "0.001"],
                    ["sweep", str(ladrc), "--vary", "plant.m_tip=0.05:0.1", "--samples", "2"]):
        line = refusal(flexcosim(*command, "--set", "plant.nope=1", cwd=tmp_path), command[0])
        assert "plant.nope" in line, line
        assert list(tmp_path.iterdir()) == [], command


@pytest.mark.parametrize("command", [
    ["study", "--steps", "0.001", "0.002"],
    ["sweep", "--vary", "plant.m_tip=0.05:0.1", "--samples", "2"],
])
def test_a_set_breaking_a_rule_between_parameters_is_refused(ladrc: Path, tmp_path: Path,
                                                              command: list[str]) -> None:
    """tau_min < tau_max is a rule across two parameters that no declared range holds: before,
    the plant refused every run at initialisation, the study exited 0 with the verdict "not
    bounded already at 0.001 s"; now one line before anything runs (as a map's axes are)."""
    out = tmp_path / "out"
    line = refusal(flexcosim(command[0], str(ladrc), *command[1:], "--set", "plant.tau_min=20",
                             "--stop-time", "0.2", "--out", str(out), cwd=tmp_path), command[0])
    assert line.endswith("--set: at the values set (plant.tau_min = 20) tau_min = 20 is out of "
                         "range: tau_min < tau_max (tau_max = 10); the FMU refuses every run "
                         "with them"), line
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def broken_plant(built: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 1's native law-1 archive whose plant FMU carries a binary that is no shared
    object (a wrong or damaged download): its description reads, its binary never loads."""
    import io
    import zipfile

    path = tmp_path_factory.mktemp("broken") / "broken-plant.ssp"
    with zipfile.ZipFile(built / "ssp" / "native" / "example1-atsmc.ssp") as source, \
            zipfile.ZipFile(path, "w") as target:
        for info in source.infolist():
            data = source.read(info.filename)
            if info.filename.endswith("FlexibleLinkPlant.fmu"):
                fmu = io.BytesIO()
                with zipfile.ZipFile(io.BytesIO(data)) as inner, zipfile.ZipFile(fmu, "w") as out:
                    for member in inner.infolist():
                        content = inner.read(member.filename)
                        out.writestr(member, b"no shared object" if member.filename.endswith(".so")
                                     else content)
                data = fmu.getvalue()
            target.writestr(info, data)
    return path


@pytest.mark.parametrize("command", [
    ["study", "--steps", "0.001", "0.002"],
    ["sweep", "--vary", "plant.m_tip=0.05:0.1", "--samples", "2"],
    ["robustness", "--axis", "plant.m_tip=0.05:0.1:2"],
])
def test_a_batch_whose_plant_never_loads_is_an_error_not_a_verdict(broken_plant: Path,
                                                                   tmp_path: Path,
                                                                   command: list[str]) -> None:
    out = tmp_path / "out"
    completed = flexcosim(command[0], str(broken_plant), *command[1:], "--stop-time", "0.2",
                          "--workers", "1", "--no-plots", "--out", str(out), cwd=tmp_path,
                          timeout=120)
    line = refusal(completed, command[0])
    assert "runs failed before stepping" in line and "loading the binary failed" in line, line
    assert completed.stdout == ""
    assert (out / "runs.jsonl").is_file()
