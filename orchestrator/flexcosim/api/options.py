"""The options of each command as a typed object: what the library checks and runs, and what
the command line parses its arguments into (docs/python-api.md, docs/commands.md).

A field is named as the command's long option with underscores (``stop_time`` for
``--stop-time``) and has the option's default, so that ``flexcosim run ARCHIVE --stop-time 2``
and ``flexcosim.run(ARCHIVE, stop_time=2)`` are the same ``RunOptions``. :meth:`check` refuses
a value of the wrong type (flexcosim.api.checked_types) or outside the option's choices in one
line; the checks of values against the archive (``set``, times, files) follow in the library
functions, with the command line's messages. Repeated ``NAME=VALUE`` options take a mapping
(``set={"plant.m_tip": 0.1}``) or the command line's texts (``set=["plant.m_tip=0.1"]``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from flexcosim.api.checked_types import check_types
from flexcosim.master.choices import ALGORITHMS, CORES, DEFAULT_ALGORITHM
from flexcosim.master.extrapolation import EXTRAPOLATION_ORDERS
from flexcosim.runs.limits import MAX_RUN_STEPS, MAX_RUNS, MAX_STEPS

#: A file or folder the caller names: a text or a path object.
PathArg = str | os.PathLike
#: ``--set component.variable=value`` options: {reference: value} or the "reference=value" texts.
Assignments = Mapping[str, Any] | Sequence[str]
#: ``replace``: {component: an FMU's path or an in-process object with ``do_step(t, h)``}, or
#: the command line's ``COMPONENT=PATH.fmu`` texts (docs/python-api.md#your-own-controller)
Replacements = Mapping[str, str | os.PathLike | object] | Sequence[str]

ERROR_ESTIMATES = ("prediction", "doubling", "extrapolation")


class OptionChoiceError(ValueError):
    """An option outside its choices, in argparse's words."""


def _choose(option: str, value: Any, choices: Sequence[Any]) -> None:
    if value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise OptionChoiceError(f"argument {option}: invalid choice: {value!r} (choose from {allowed})")


def assignment_texts(given: Assignments | None) -> list[str]:
    """``set=`` / ``component_step=`` as the command line's ``NAME=VALUE`` texts (True as
    ``true``, a float as ``repr`` writes it), in the order given."""
    if given is None:
        return []
    if isinstance(given, Mapping):
        return [f"{name}={_value_text(value)}" for name, value in given.items()]
    return list(given)


def replacement_sources(given: Replacements | None) -> dict[str, Any]:
    """``replace=`` as {component: FMU path or object}: a mapping as given, the command line's
    ``COMPONENT=PATH.fmu`` texts parsed (a component named twice refused in one line)."""
    if not given:
        return {}
    if isinstance(given, Mapping):
        return dict(given)
    # deferred: the SSP package (lxml) only for a replacement
    from flexcosim.system.replacement import replacement_mapping

    return dict(replacement_mapping(list(given)))


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


class Options:
    """What every command's options share: the check and the command line's namespace."""

    #: option -> choices, checked by :meth:`check` (a list option: each of its items)
    CHOICES: ClassVar[Mapping[str, Sequence[Any]]] = {}

    def check(self) -> None:
        """Types first (one line naming the keyword), then the choices (argparse's line)."""
        check_types(self)
        for name, choices in self.CHOICES.items():
            value = getattr(self, name)
            for item in value if isinstance(value, (list, tuple)) else [value]:
                _choose(f"--{name.replace('_', '-')}", item, choices)

    @classmethod
    def from_namespace(cls, args: Any) -> Options:
        """The options of a parsed command line (argparse's namespace: the same names)."""
        return cls(**{f.name: getattr(args, f.name) for f in fields(cls)  # type: ignore[call-arg]
                      if hasattr(args, f.name)})


@dataclass
class RunOptions(Options):
    """``flexcosim run``: one co-simulation (docs/cosimulation.md#the-run-command).

    ``replace``: components replaced by other FMUs or in-process objects
    (docs/cosimulation.md#bring-your-own-controller); ``real_time``: the macro steps paced to
    the wall clock at that factor of real time (docs/cosimulation.md#real-time-pacing).
    """

    stop_time: float | None = None
    step: float | None = None
    algorithm: str = DEFAULT_ALGORITHM
    set: Assignments | None = None
    component_step: Mapping[str, int] | Sequence[str] | None = None
    output: PathArg | None = None
    output_interval: float | None = None
    plot: PathArg | None = None
    core: str = "auto"
    extrapolation: int = 0
    input_derivatives: bool = False
    max_steps: float = MAX_RUN_STEPS
    log: PathArg | None = None
    adaptive: bool = False
    rtol: float | None = None
    atol: float | None = None
    min_step: float | None = None
    max_step: float | None = None
    initial_step: float | None = None
    error_estimate: str = "prediction"
    no_rollback: bool = False
    replace: Replacements | None = None
    real_time: float | None = None

    CHOICES: ClassVar[Mapping[str, Sequence[Any]]] = {
        "algorithm": ALGORITHMS, "core": CORES, "extrapolation": EXTRAPOLATION_ORDERS,
        "error_estimate": ERROR_ESTIMATES}


@dataclass
class BatchOptions(Options):
    """What study, sweep, stability and robustness share: the runs' analysis, the roles, the
    limits and where the runs execute (docs/cosimulation.md#runs-of-studies-and-sweeps)."""

    stop_time: float | None = None
    bound: float = 1.0
    plant: str | None = None
    controller: str | None = None
    reference: str | None = None
    max_runs: int = MAX_RUNS
    max_steps: float = MAX_STEPS
    set: Assignments | None = None
    native: bool = False
    out: PathArg | None = None
    workers: int | None = None
    scheduler: str | None = None
    no_plots: bool = False
    replace: Replacements | None = None


@dataclass
class StudyOptions(BatchOptions):
    """``flexcosim study``: a step-size study (docs/cosimulation.md#step-size-studies)."""

    transient: float | None = None  # excluded from RMS, max and boundedness [s]
    steps: Sequence[float] = ()
    algorithms: Sequence[str] = ALGORITHMS
    controller_steps: Sequence[float] | None = None
    extrapolation: Sequence[int] = (0,)
    input_derivatives: bool = False
    reference_step: float | None = None
    error_grid: float | None = None

    CHOICES: ClassVar[Mapping[str, Sequence[Any]]] = {
        "algorithms": ALGORITHMS, "extrapolation": EXTRAPOLATION_ORDERS}


@dataclass
class SweepOptions(BatchOptions):
    """``flexcosim sweep``: Monte Carlo or grid sweeps (docs/cosimulation.md#parameter-sweeps)."""

    transient: float | None = None  # excluded from RMS, max and boundedness [s]
    vary: Sequence[str] = ()
    samples: int | None = None
    grid: int | None = None
    seed: int = 0
    algorithm: str = DEFAULT_ALGORITHM
    step: float | None = None
    extrapolation: int = 0
    controller_step: float | None = None

    CHOICES: ClassVar[Mapping[str, Sequence[Any]]] = {
        "algorithm": ALGORITHMS, "extrapolation": EXTRAPOLATION_ORDERS}


@dataclass
class StabilityOptions(BatchOptions):
    """``flexcosim stability``: predicted stability limits (docs/cosimulation.md#predicted-stability)."""

    transient: float | None = None  # excluded from RMS, max and boundedness [s]
    steps: Sequence[float] = ()
    algorithms: Sequence[str] = ALGORITHMS
    controller_multiples: Sequence[int] = (1,)
    extrapolation: Sequence[int] = (0,)
    extrapolate_at: float = 0.5
    theta_op: float = 0.0
    measure: bool = False
    growth_time: float = 200.0

    CHOICES: ClassVar[Mapping[str, Sequence[Any]]] = {
        "algorithms": ALGORITHMS}


@dataclass
class RobustnessOptions(BatchOptions):
    """``flexcosim robustness``: maps of the bounded region (docs/robustness.md#maps)."""

    axis: Sequence[str] | None = None
    scale: Sequence[str] | None = None
    steps: Sequence[float] | None = None
    resolution: float = 0.02
    window: float | None = None
    band: float = 0.02
    drift: float = 0.05
    step: float | None = None
    algorithm: str = DEFAULT_ALGORITHM
    combined: int | None = None
    combined_axes: str | None = None
    extrapolation: int = 0

    CHOICES: ClassVar[Mapping[str, Sequence[Any]]] = {
        "algorithm": ALGORITHMS, "extrapolation": EXTRAPOLATION_ORDERS}


@dataclass
class BuildOptions(Options):
    """``flexcosim build``: where the FMUs and archives are written (docs/commands.md)."""

    out: PathArg = "build"


__all__ = ["BatchOptions", "BuildOptions", "RobustnessOptions", "RunOptions", "StabilityOptions",
           "StudyOptions", "SweepOptions", "assignment_texts", "replacement_sources"]
