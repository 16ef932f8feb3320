"""Bad options of ``flexcosim run`` found by trying them as a hostile user would: each refused
in one line naming the option, before anything runs and before any file is written
(docs/commands.md); Ctrl-C at any moment of the start ends with one line and status 130."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def archive(built: Path) -> Path:
    return built / "ssp" / "native" / "example1-cf-atsmc.ssp"


def flexcosim(*arguments: str, cwd: Path = REPO_ROOT, timeout: float = 120
              ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", *arguments], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def refusal(completed: subprocess.CompletedProcess, command: str = "run") -> str:
    """The one line of a refusal (status 1 or argparse's 2)."""
    assert completed.returncode in (1, 2), (completed.returncode, completed.stderr)
    lines = completed.stderr.splitlines()
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith(f"flexcosim {command}: error: "), lines[0]
    return lines[0]


def files_in(folder: Path) -> list[str]:
    return sorted(path.name for path in folder.iterdir())


# -- outputs that would overwrite each other ---------------------------------------------------

@pytest.mark.parametrize("options, words", [
    (["--output", "r.csv", "--log", "r.steps.csv"],
     ["--log r.steps.csv: is also the step log of --adaptive --output r.csv (r.steps.csv)"]),
    (["--output", "r.csv", "--plot", "p.png", "--log", "p.steps.png"],
     ["--log p.steps.png: is also the step figure of --adaptive --plot p.png (p.steps.png)"]),
])
def test_adaptive_side_files_may_not_collide(archive: Path, tmp_path: Path, options: list[str],
                                             words: list[str]) -> None:
    line = refusal(flexcosim("run", str(archive), "--adaptive", "--stop-time", "0.1", *options,
                             cwd=tmp_path))
    for word in words:
        assert word in line, line
    assert files_in(tmp_path) == []


# -- Ctrl-C while the command starts ----------------------------------------------------------

CTRL_C_DURING_IMPORT = """
import signal, sys

MODULE = sys.argv[1]
# Python's own SIGINT handler, as a terminal gives it: a parent that ignores SIGINT (a job
# started in the background of a shell without job control) would make the signal do nothing
signal.signal(signal.SIGINT, signal.default_int_handler)

class CtrlC:
    # a real SIGINT at the moment the command first imports this module: Ctrl-C there
    def find_spec(self, name, path=None, target=None):
        if name == MODULE:
            sys.meta_path.remove(self)
            signal.raise_signal(signal.SIGINT)
        return None

sys.meta_path.insert(0, CtrlC())
sys.argv = ["flexcosim", "run", *sys.argv[2:]]
import runpy
runpy.run_module("flexcosim", run_name="__main__")
"""


@pytest.mark.parametrize("module", ["flexcosim.cli.main", "argparse", "flexcosim.master.choices",
                                    "flexcosim.cli.run_cmd", "flexcosim.api.running",
                                    "flexcosim.master.execution",
                                    "flexcosim.runs.progress"])
def test_ctrl_c_at_start_is_one_line_and_130(archive: Path, tmp_path: Path, module: str) -> None:
    """SIGINT while the command imports its machinery (the first ~0.15 s of a run, before
    any handler of the run's own): one line, status 130, never a traceback, nothing written."""
    completed = subprocess.run([sys.executable, "-c", CTRL_C_DURING_IMPORT, module, str(archive),
                                "--stop-time", "0.05", "--output", "r.csv"], cwd=tmp_path,
                               capture_output=True, text=True, timeout=60)
    assert "Traceback" not in completed.stderr, completed.stderr
    assert completed.returncode == 130, (completed.returncode, completed.stderr)
    assert len(completed.stderr.splitlines()) == 1, completed.stderr
    assert "interrupted" in completed.stderr
    assert files_in(tmp_path) == []


# -- the adaptive options, each blamed for itself ------------------------------------------------

@pytest.mark.parametrize("options, words", [
    (["--initial-step", "0"], ["--initial-step 0.0: must be a positive number of seconds"]),
    (["--min-step", "0.01", "--max-step", "0.001"],
     ["--min-step 0.01: must not exceed --max-step 0.001"]),
    (["--atol", "-1e-3"], ["--atol -0.001: must be a finite number >= 0"]),
    (["--rtol", "-1E+2"], ["--rtol -100.0: must be a finite number >= 0"]),
    (["--min-step", "-.5e-3"], ["--min-step -0.0005: must be a positive number of seconds"]),
])
def test_each_adaptive_option_is_blamed_for_itself(archive: Path, tmp_path: Path,
                                                  options: list[str], words: list[str]) -> None:
    line = refusal(flexcosim("run", str(archive), "--adaptive", "--stop-time", "0.1",
                             "--output", "r.csv", *options, cwd=tmp_path))
    for word in words:
        assert word in line, line
    assert files_in(tmp_path) == []


# -- a run killed outright ---------------------------------------------------------------------

def test_the_next_run_removes_the_part_file_a_killed_run_left(archive: Path, tmp_path: Path
                                                              ) -> None:
    """SIGKILL cannot be caught: the temporary .r.csv.*.part stays. The next run writing
    r.csv removes it (it is no live writer's: none holds its lock), and only it."""
    process = subprocess.Popen([sys.executable, "-m", "flexcosim", "run", str(archive),
                                "--stop-time", "100000", "--output", "r.csv", "--core", "python"],
                               cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".r.csv.*.part")) and time.monotonic() < deadline:
        time.sleep(0.1)
    process.kill()
    process.wait(timeout=30)
    assert len(list(tmp_path.glob(".r.csv.*.part"))) == 1
    (tmp_path / ".other.csv.abcd1234.part").write_text("another output's")
    completed = flexcosim("run", str(archive), "--stop-time", "0.05", "--output", "r.csv",
                          cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert files_in(tmp_path) == [".other.csv.abcd1234.part", "r.csv"]


# -- an archive with a symbolic link -----------------------------------------------------------

def test_an_archive_with_a_symlinked_folder_is_refused_in_one_line(archive: Path,
                                                                   tmp_path: Path) -> None:
    """A zip member ``resources`` that is a symbolic link (to /tmp), then the real members
    under resources/: before, a bare "[Errno 20] Not a directory"."""
    import stat
    import zipfile

    linked = tmp_path / "linked.ssp"
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(linked, "w") as target:
        link = zipfile.ZipInfo("resources")
        link.create_system = 3
        link.external_attr = (stat.S_IFLNK | 0o777) << 16
        target.writestr(link, "/tmp")
        for info in source.infolist():
            target.writestr(info, source.read(info.filename))
    completed = subprocess.run([sys.executable, "-m", "flexcosim", "run", str(linked),
                                "--stop-time", "0.01", "--output", "r.csv"], cwd=tmp_path,
                               capture_output=True, text=True, timeout=60,
                               env={**os.environ, "FLEXCOSIM_CACHE_DIR": str(tmp_path / "cache")})
    line = refusal(completed)
    assert line.endswith("linked.ssp: archive member 'resources' is a symbolic link; an SSP "
                         "archive holds files and folders only"), line
    assert not (tmp_path / "r.csv").exists()
