"""The documentation says what the code does: the option tables of docs/commands.md are the
parser's own rendering, the defaults the pages state are the code's, and README's commands
and Python snippet, run as written in a fresh folder, print and write what README says."""

from __future__ import annotations

import inspect
import re
import shlex
import subprocess
import sys
from pathlib import Path

from flexcosim.cli import reference as cli_reference
from flexcosim.cli.main import make_parser
from flexcosim.master.choices import DEFAULT_ALGORITHM
from flexcosim.master.execution import Master

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_the_option_tables_of_docs_commands_are_current() -> None:
    """Renew with: python -m flexcosim.cli.reference --write docs/commands.md"""
    page = (DOCS / "commands.md").read_text()
    block = cli_reference.render(make_parser())
    assert cli_reference.replace_block(page, block) == page


def test_the_default_scheme_is_the_one_the_docs_name() -> None:
    """docs/cosimulation.md: 'Gauss-Seidel (the default)', for the Master and every command."""
    assert "### Gauss-Seidel (the default)" in (DOCS / "cosimulation.md").read_text()
    assert DEFAULT_ALGORITHM == "gauss-seidel"
    assert inspect.signature(Master).parameters["algorithm"].default == DEFAULT_ALGORITHM
    commands = cli_reference._subcommands(make_parser())
    for name, (_, command) in commands.items():
        action = command._option_string_actions.get("--algorithm")
        if action is not None:
            assert action.default == DEFAULT_ALGORITHM, name


def test_every_page_the_docs_index_lists_exists() -> None:
    index = (DOCS / "README.md").read_text()
    for page in DOCS.glob("*.md"):
        if page.name != "README.md":
            assert f"({page.name})" in index, f"docs/README.md does not list {page.name}"


# -- README's commands, each executed as written ----------------------------------------------

README = DOCS.parent / "README.md"
#: README's shell lines that no test runs: they build, demo or test the whole project (minutes)
TOO_LONG = ("make ",)


def _blocks(language: str) -> list[str]:
    """README's fenced blocks of ``language`` ("" for plain ones), in order."""
    blocks, current, kind = [], None, ""
    for line in README.read_text().splitlines():
        if line.startswith("```") and current is None:
            current, kind = [], line[3:].strip()
        elif line.startswith("```"):
            if kind == language:
                blocks.append("".join(f"{text}\n" for text in current))
            current = None
        elif current is not None:
            current.append(line)
    return blocks


def _readme_commands() -> list[str]:
    """Every command of README's ``sh`` blocks, comments dropped."""
    lines = [line.split("#")[0].strip() for block in _blocks("sh") for line in block.splitlines()]
    return [line for line in lines if line]


def _as_run_here(command: str) -> list[str]:
    """A README command for this interpreter: ``.venv/bin/TOOL`` is ``python -m TOOL``."""
    words = shlex.split(command)
    assert words[0].startswith(".venv/bin/"), command
    return [sys.executable, "-m", words[0].removeprefix(".venv/bin/"), *words[1:]]


def _run_in_checkout_like(folder: Path, built: Path, command: list[str]
                          ) -> subprocess.CompletedProcess:
    """Run in ``folder`` with ``build`` there being the test session's build, as in a
    checkout after ``make build``."""
    (folder / "build").symlink_to(built, target_is_directory=True)
    return subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=300)


def _one(pattern: str) -> str:
    found = [c for c in _readme_commands() if re.search(pattern, c)]
    assert len(found) == 1, (pattern, found)
    return found[0]


def test_every_readme_command_is_run_by_a_test() -> None:
    tested = [_one(r"flexcosim run "), _one(r"fmpy simulate ")]
    rest = [c for c in _readme_commands() if c not in tested and not c.startswith(TOO_LONG)]
    assert rest == [], f"README commands no test runs: {rest}"


def test_readmes_first_run_prints_and_writes_what_it_shows(built: Path, tmp_path: Path) -> None:
    completed = _run_in_checkout_like(tmp_path, built, _as_run_here(_one(r"flexcosim run ")))
    assert completed.returncode == 0, completed.stderr
    shown = _blocks("")[0].strip().splitlines()   # the plain block right after the command
    printed = completed.stdout.strip().splitlines()
    assert len(printed) == len(shown), (printed, shown)
    for line, expected in zip(printed, shown):
        pattern = re.escape(expected).replace(re.escape("2.97"), r"[0-9.]+")  # the wall time
        assert re.fullmatch(pattern, line), (line, expected)
    rows = (tmp_path / "first-run.csv").read_text().splitlines()
    assert len(rows) == 1 + 10001 and rows[0].startswith('"time"')
    assert (tmp_path / "first-run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build", "first-run.csv", "first-run.png"]


def test_readmes_fmpy_command_writes_what_it_says(built: Path, tmp_path: Path) -> None:
    completed = _run_in_checkout_like(tmp_path, built, _as_run_here(_one(r"fmpy simulate ")))
    assert completed.returncode == 0, completed.stderr
    said = re.search(r"writes `plant.csv`: .*?theta =\s+(\S+) rad, (\S+) rad/s\) over its default "
                     r"(\d+) s, (\d+) rows of `time` and its (\d+) outputs", README.read_text(),
                     flags=re.S)
    assert said, "README no longer says what the fmpy command writes"
    theta0, dtheta0, stop, n_rows, n_outputs = said.groups()
    rows = [line.split(",") for line in (tmp_path / "plant.csv").read_text().splitlines()]
    assert len(rows) == 1 + int(n_rows) and len(rows[0]) == 1 + int(n_outputs)
    header = [name.strip('"') for name in rows[0]]
    first, last = dict(zip(header, map(float, rows[1]))), dict(zip(header, map(float, rows[-1])))
    assert (first["time"], first["theta"], first["dtheta"]) == (0.0, float(theta0), float(dtheta0))
    assert last["time"] == float(stop) and first["tau_applied"] == last["tau_applied"] == 0.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build", "plant.csv"]


def test_readmes_python_snippet_runs_as_a_script(built: Path, tmp_path: Path) -> None:
    """Saved as a plain script (no ``if __name__ == "__main__":``) and run: it prints what its
    last comment says, and writes nothing."""
    snippet = _blocks("python")[0]
    expected = re.search(r"^# prints: (.*)$", snippet, flags=re.M).group(1)
    (tmp_path / "snippet.py").write_text(snippet)
    completed = _run_in_checkout_like(tmp_path, built, [sys.executable, "snippet.py"])
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == expected and completed.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build", "snippet.py"]
