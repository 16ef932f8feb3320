"""flexcosim's Python API: build, load, run, study, sweep and robustness from a script.

Each function takes the options of the command of the same name as keyword arguments (the
long option with underscores: ``stop_time=`` for ``--stop-time``) and runs that command's own
code: the API and the command line accept the same input, apply the same defaults and refuse
the same mistakes with the same one-line message, raised here as :class:`FlexcosimError`.
Nothing is printed; files are written only where ``output=``/``out=`` asks.
Documented with executed examples in docs/python-api.md.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.cli import main as cli
from flexcosim.cli.main import CliError, _cmd_run, load_system, make_parser
from flexcosim.cli.run_command import RunFailedError
from flexcosim.master.result_files import read_result
from flexcosim.packaging.project import build_all


class FlexcosimError(Exception):
    """A refused option or a failed command, with the command line's one-line message."""


class _RaisingParser(argparse.ArgumentParser):
    """The command line's parser, raising FlexcosimError instead of exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise FlexcosimError(f"{self.prog}: error: {message}")


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _command(name: str) -> argparse.ArgumentParser:

    parser = make_parser(parser_class=_RaisingParser)
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return actions[0].choices[name]


def _argv(command: argparse.ArgumentParser, options: Mapping[str, Any]) -> list[str]:
    """``options`` as the command's arguments: True for a flag; a mapping for a repeated
    ``NAME=VALUE`` option (``set={"plant.m_tip": 0.1}``); a list for a repeated option or
    one of several values (``steps=[1e-3, 2e-3]``)."""
    argv: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        action = command._option_string_actions.get(flag)
        if action is None:
            raise FlexcosimError(f"{command.prog}: error: no option {key}= ({flag})")
        if value is None or (value is False and action.nargs == 0):
            continue
        if action.nargs == 0:
            argv.append(flag)
        elif isinstance(value, Mapping):
            for name, item in value.items():
                argv += [flag, f"{name}={_value_text(item)}"]
        elif isinstance(value, (list, tuple)) and action.nargs in ("+", "*"):
            argv += [flag, *map(_value_text, value)]
        elif isinstance(value, (list, tuple)):
            for item in value:
                argv += [flag, _value_text(item)]
        else:
            argv += [flag, _value_text(value)]
    return argv


def parse(command: str, positional: list[str], options: Mapping[str, Any]) -> argparse.Namespace:
    """The options the command line would read from ``flexcosim COMMAND ...``."""
    parser = _command(command)
    return parser.parse_args([*positional, *_argv(parser, options)])


@contextlib.contextmanager
def _quiet(command: str) -> Iterator[io.StringIO]:
    """The command's own code with its printing captured and its errors as FlexcosimError."""

    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(io.StringIO()):
            yield printed
    except SystemExit as exit_:  # a run interrupted by a signal ends the command so
        raise KeyboardInterrupt(f"flexcosim {command}: interrupted (exit status {exit_.code})") from None
    except (CliError, OSError, ValueError, RuntimeError, KeyError) as error:
        if isinstance(error, FlexcosimError):
            raise
        raise FlexcosimError(f"flexcosim {command}: error: {error}") from None


@dataclass
class RunResult:
    """One run's recorded columns and what it was: ``result["plant.theta"]`` is a numpy
    array, ``columns`` the names (``time`` first), ``summary`` the command's summary line,
    ``error`` why it ended early (None if it did not), ``options`` what it was run with."""

    data: np.ndarray
    summary: str
    options: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    output: Path | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def columns(self) -> list[str]:
        return list(self.data.dtype.names or ())

    @property
    def ok(self) -> bool:
        return self.error is None


def build(out: str | Path = "build") -> list[Path]:
    """Build the FMUs and .ssp archives into ``out`` (``flexcosim build``); the paths."""

    with _quiet("build"):
        return build_all(Path(out))


def load(archive: str | Path, set: Mapping[str, Any] | None = None):
    """An .ssp archive, .ssd file or unpacked folder as a System, with ``set`` overrides
    checked against the FMUs as ``--set`` is."""

    args = parse("run", [str(archive)], {"set": set})
    with _quiet("run"):
        return load_system(args.ssp, args.set)


def run(archive: str | Path, **options: Any) -> RunResult:
    """One co-simulation (``flexcosim run``): ``stop_time``, ``step``, ``algorithm``,
    ``set``, ``component_step``, ``output`` (a .csv, .mat or .npz to keep), ... . A run
    that fails midway returns the rows it recorded, with ``error`` set."""

    kept = options.get("output")
    with tempfile.TemporaryDirectory(prefix="flexcosim-run-") as scratch:
        target = Path(kept) if kept else Path(scratch) / "run.npz"
        args = parse("run", [str(archive)], {**options, "output": str(target)})
        error = None
        with _quiet("run") as printed:
            try:
                _cmd_run(args)
            except RunFailedError as failure:
                error = str(failure)
        data = read_result(target)
    lines = printed.getvalue().strip().splitlines()
    summary = lines[0].removeprefix(f"{target}: ") if lines else ""
    return RunResult(data, summary, vars(args), error, Path(kept) if kept else None)


def _batch(command: str, positional: list[str], options: Mapping[str, Any]):
    """A study, sweep or map run by its command's code; its result object. Without ``out``
    it works in a temporary folder (no resume, no files kept) and draws no figures."""

    options = dict(options)
    with tempfile.TemporaryDirectory(prefix=f"flexcosim-{command}-") as scratch:
        if options.get("out") is None:
            options.update(out=scratch, no_plots=True)
        args = parse(command, positional, options)
        with _quiet(command):
            return getattr(cli, f"_cmd_{command}")(args)


def study(archive: str | Path, steps: list[float], **options: Any):
    """A step-size study (``flexcosim study``); its result: ``runs``, ``orders``
    (verification-grade, per algorithm), ``boundaries``, as in results.json."""
    return _batch("study", [str(archive)], {"steps": steps, **options})


def sweep(archive: str | Path, vary: list[str], **options: Any):
    """A parameter sweep (``flexcosim sweep``): ``vary=["plant.m_tip=0:0.1"]`` with
    ``samples=`` or ``grid=``; its result: ``runs`` and the summary statistics."""
    return _batch("sweep", [str(archive)], {"vary": vary, **options})


def robustness(archives: str | Path | list[str | Path], **options: Any):
    """Maps of the bounded region (``flexcosim robustness``): ``axis=[...]``, ``scale=``,
    ``steps=``, ``algorithm=``; its result: the runs and the bounded bands per axis."""
    paths = [archives] if isinstance(archives, (str, Path)) else list(archives)
    return _batch("robustness", [str(p) for p in paths], options)
