"""The Python API (flexcosim.api, installed as ``flexcosim``): the examples of
docs/python-api.md run as they are written, and the API refuses what the command line
refuses, with the same one-line message."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import flexcosim

REPO_ROOT = Path(__file__).resolve().parents[2]
PAGE = REPO_ROOT / "docs" / "python-api.md"


def _examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)


def test_the_page_has_examples() -> None:
    assert len(_examples()) >= 5


def test_the_examples_of_docs_python_api_run(built: Path, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """Every example, in order, in one namespace, from a folder whose build/ is the build."""
    (tmp_path / "build").symlink_to(built.resolve(), target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for number, example in enumerate(_examples(), start=1):
        exec(compile(example, f"docs/python-api.md example {number}", "exec"), namespace)
    assert namespace["result"].ok
    assert not list(tmp_path.glob("*.csv"))  # nothing written without output=


def _cli_run(archive: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive),
                           "--output", "/dev/null.csv", *options], capture_output=True, text=True)


def test_a_refusal_is_the_command_lines_line(built: Path) -> None:
    archive = built / "ssp" / "example1-cf-atsmc.ssp"
    cli = _cli_run(archive, "--set", "plant.m_tip=-1")
    assert cli.returncode == 1
    with pytest.raises(flexcosim.FlexcosimError) as refusal:
        flexcosim.run(archive, set={"plant.m_tip": -1})
    assert str(refusal.value) == cli.stderr.strip()


def test_a_failed_run_returns_its_rows_and_the_command_lines_message(built: Path,
                                                                      tmp_path: Path) -> None:
    """tau_min = 11 > tau_max passes --set's range check and fails in the FMU."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    cli = subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive),
                          "--stop-time", "0.5", "--set", "plant.tau_min=11",
                          "--output", str(tmp_path / "cli.csv")], capture_output=True, text=True)
    result = flexcosim.run(archive, stop_time=0.5, set={"plant.tau_min": 11})
    assert cli.returncode == 1 and not result.ok
    assert cli.stderr.strip().splitlines()[-1] == f"flexcosim run: error: {result.error}".replace(
        str(result.options["output"]), str(tmp_path / "cli.csv"))


def test_unknown_keywords_and_wrong_values_are_refused(built: Path) -> None:
    archive = built / "ssp" / "example1-cf-atsmc.ssp"
    with pytest.raises(flexcosim.FlexcosimError, match="no option stop_tme="):
        flexcosim.run(archive, stop_tme=1)
    with pytest.raises(flexcosim.FlexcosimError, match="--algorithm: invalid choice"):
        flexcosim.run(archive, algorithm="gauss")


def test_output_keeps_the_rows_in_the_format_of_its_extension(built: Path, tmp_path: Path) -> None:
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    result = flexcosim.run(archive, stop_time=0.2, output=tmp_path / "run.csv")
    from flexcosim.master.result_files import read_result

    kept = read_result(tmp_path / "run.csv")
    assert result.output == tmp_path / "run.csv"
    assert kept.dtype.names == result.data.dtype.names
    assert all((kept[name] == result[name]).all() for name in result.columns)


def test_version() -> None:
    import flexcosim

    assert flexcosim.__version__ == flexcosim.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+", flexcosim.__version__)
