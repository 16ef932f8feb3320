"""Checks of a study, sweep or map before anything runs: every option in range and consistent
with the others and with the archive, the output folder writable, and the number of runs and
of macro steps within limits that explicit options raise. Each problem is one line naming the
option, the value and what is allowed (a :class:`flexcosim.runs.setup.SetupError`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from flexcosim.files import probe_writable
from flexcosim.runs.limits import MAX_RUN_STEPS, MAX_RUNS, MAX_STEPS  # noqa: F401 (re-exported)
from flexcosim.runs.run import RunSpec
from flexcosim.runs.setup import SetupError
from flexcosim.system.archive_path import archive_path_problem
from flexcosim.system.model import (
    ParameterValue,
    System,
    SystemDefinitionError,
    integer_multiple,
)
from flexcosim.system.settings import SettingError, apply_settings
from flexcosim.system.ssp import read_system


def step_multiple(value: float, base: float, what: str) -> int:
    """:func:`integer_multiple` with the error as a :class:`SetupError`."""
    try:
        return integer_multiple(value, base, what)
    except SystemDefinitionError as error:
        raise SetupError(str(error)) from None




@dataclass(frozen=True)
class Limits:
    """How many runs, and macro steps over all runs, a batch may have before it is refused."""

    runs: int = MAX_RUNS
    steps: float = MAX_STEPS

    def __post_init__(self) -> None:
        if not self.runs >= 1:
            raise SetupError(f"--max-runs {self.runs}: must be at least 1")
        if not (self.steps >= 1 and math.isfinite(self.steps)):
            raise SetupError(f"--max-steps {self.steps:g}: must be a finite number >= 1")

    def check_runs(self, count: float, what: str) -> None:
        """Refuse ``count`` runs above the limit (before anything is laid out or allocated)."""
        if count > self.runs:
            raise SetupError(f"{what} makes {count:.4g} runs, more than the limit {self.runs}: "
                             f"lower it or raise the limit with --max-runs")

    def check_steps(self, specs: Iterable[RunSpec]) -> None:
        total = sum(spec.n_steps for spec in specs)
        if total > self.steps:
            raise SetupError(f"the runs make {total:.4g} macro steps in all, more than the limit "
                             f"{self.steps:.4g}: use longer steps, a shorter --stop-time or fewer "
                             f"runs, or raise the limit with --max-steps")


def check_output_folder(out: Path | None, option: str = "--out") -> None:
    """Prove that ``out`` can be created and written now, not after hours of runs. The
    missing folders are created for the proof and removed again (flexcosim.files
    .probe_writable): a command refused later leaves nothing behind, not even its default
    results/ folder; the run store creates the folder when it stores the first run."""
    if out is None:
        return
    out = Path(out)
    problem = ("it is a file, not a folder" if out.exists() and not out.is_dir()
               else probe_writable(out / ".write-test"))
    if problem is not None:
        raise SetupError(f"{option} {out}: cannot write there ({problem})")


def check_positive(value: float | None, option: str, allow_zero: bool = False) -> None:
    """A finite number > 0 (>= 0 with ``allow_zero``), or a SetupError naming the option."""
    if value is None:
        return
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        wanted = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise SetupError(f"{option} {value:g}: must be {wanted}")


def read_archive(ssp: Path) -> System:
    """Read the archive for planning (one line if it does not exist or is invalid)."""

    path = Path(ssp)
    check_archive_path(path)
    return read_system(path)


def check_archive_path(path: Path) -> None:
    """An archive, .ssd or unpacked folder that exists and is a regular file or a folder (a
    device such as /dev/zero or a FIFO would be read for ever); a SetupError otherwise."""

    problem = archive_path_problem(path)
    if problem:
        raise SetupError(problem)


def check_overrides(system: System, values: dict[str, ParameterValue],
                    option: str = "--set") -> dict[str, ParameterValue]:
    """Check ``values`` against the FMUs as every command does (flexcosim.system.settings) and set
    them on ``system``; the values as set, of the FMUs' types."""

    try:
        return apply_settings(system, values, option)
    except SettingError as error:
        raise SetupError(str(error)) from None


def check_input_derivatives(system: System, extrapolation: Iterable[int] = (0,)) -> None:
    """``--input-derivatives``, checked on the FMUs' model descriptions before any run (else
    every run fails at set-up): FMI 2.0 FMUs, one with inputs that declares
    canInterpolateInputs (the native build), and no input extrapolation beside them
    (flexcosim.master.input_derivatives; docs/cosimulation.md#input-derivatives)."""
    # deferred: FMPy and the input-derivative machinery only for this option
    from fmpy import read_model_description

    from flexcosim.master.input_derivatives import check_descriptions

    orders = sorted({k for k in extrapolation if k})
    if orders:
        raise SetupError(f"--input-derivatives with --extrapolation {orders[0]}: the derivatives "
                         "replace the extrapolation, give one of the two")
    try:
        check_descriptions({name: read_model_description(str(component.fmu))
                            for name, component in system.components.items()})
    except SystemDefinitionError as error:
        raise SetupError(str(error)) from None


def run_window(system: System, stop_time: float | None, transient: float | None,
               bound: float) -> tuple[float, float]:
    """(stop time, transient) of the runs, checked: the transient lies inside the run."""
    check_positive(stop_time, "--stop-time")
    check_positive(bound, "--bound", allow_zero=True)
    check_positive(transient, "--transient", allow_zero=True)
    stop = stop_time if stop_time is not None else system.stop_time
    if stop is None or not stop > system.start_time:
        raise SetupError("no stop time: give --stop-time or set the DefaultExperiment")
    span = stop - system.start_time
    window = transient if transient is not None else 0.25 * span
    if window >= span:
        raise SetupError(f"--transient {window:g}: must be shorter than the run "
                         f"({span:g} s from {system.start_time:g} s to {stop:g} s)")
    return float(stop), float(window)


def check_verdict_options(options) -> None:
    """The thresholds of a map's verdict (flexcosim.analysis.verdict.VerdictOptions):
    --bound and --band finite and > 0, --drift finite and >= 0, --window finite and > 0
    (a negative or NaN threshold would call every run diverged or every gain drifting)."""
    check_positive(options.bound, "--bound")
    check_positive(options.band, "--band")
    check_positive(options.drift, "--drift", allow_zero=True)
    check_positive(options.window, "--window")
