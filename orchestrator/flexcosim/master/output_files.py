"""The files one ``flexcosim run`` writes, by the option that names each, and the check that
no two of them are the same file and none is an input of the run (docs/commands.md).

A run writes ``--output``, ``--log`` and ``--plot``, and with ``--adaptive`` two files named
after them: the step log ``<output>.steps.csv`` and, with ``--plot``, the step figure
``<plot>.steps.png``. Writing one over another would lose it without a word, so a collision
is refused, in one line naming both, before anything runs. Standard library only: this is on
the path of every run (docs/cosimulation.md, "Start-up").
"""

from __future__ import annotations

import os
from pathlib import Path


class OutputCollisionError(ValueError):
    """Two outputs of a run that are the same file, or an output that is an input."""


def step_log_path(output: Path) -> Path:
    """``run.csv`` -> ``run.steps.csv`` (any extension): the step log of an adaptive run."""
    output = Path(output)
    return output.with_name(output.stem + ".steps.csv")


def step_figure_path(plot: Path) -> Path:
    """``p.png`` -> ``p.steps.png``: the step-size figure of an adaptive run's ``--plot``."""
    return Path(plot).with_suffix(".steps.png")


def run_output_files(output: Path | None, log: Path | None = None, plot: Path | None = None,
                     adaptive: bool = False) -> dict[str, Path]:
    """Every file a run writes, keyed by how a message names it; the files named after
    another option come first, so that a collision is reported on the option the user gave.
    ``output`` None: the rows stay in memory (a run of the library), no step log is written."""
    files: dict[str, Path] = {}
    if adaptive:
        if output is not None:
            files[f"the step log of --adaptive --output {output}"] = step_log_path(output)
        if plot is not None:
            files[f"the step figure of --adaptive --plot {plot}"] = step_figure_path(plot)
    if output is not None:
        files["--output"] = Path(output)
    if log is not None:
        files["--log"] = Path(log)
    if plot is not None:
        files["--plot"] = Path(plot)
    return files


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (equal once resolved, or the same inode)."""
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_distinct(files: dict[str, Path], inputs: list[Path]) -> None:
    """Refuse an output that is one of the run's inputs (the archive, its .ssd or FMUs) or
    the same file as another output, in one line naming the option and the other one."""
    seen: list[tuple[str, Path]] = []
    for option, path in files.items():
        for source in inputs:
            if same_file(path, source):
                raise OutputCollisionError(f"{_named(option, path)}: is an input of the run "
                                           f"({source}); give another file name")
        for other, earlier in seen:
            if same_file(path, earlier):
                also = (f"given to {other}" if other.startswith("--")
                        else _named(other, earlier))
                raise OutputCollisionError(f"{_named(option, path)}: is also {also}; give "
                                           "each output its own file")
        seen.append((option, path))


def _named(option: str, path: Path) -> str:
    """``--log r.steps.csv``, or ``the step log of ... (r.steps.csv)``."""
    return f"{option} {path}" if option.startswith("--") else f"{option} ({path})"
