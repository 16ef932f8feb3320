"""Robustness maps: where each controller variant stays bounded, one axis at a time.

``flexcosim robustness A.ssp B.ssp --axis plant.m_tip=0:0.2 --scale actuator=plant.tau_min,
plant.tau_max:0.1:1 --steps 0.001 0.05`` runs every archive (one controller variant each) at
the points of every axis, the other parameters at the archive's nominal values, then bisects
every boundary between two neighbouring values of different verdicts to a stated resolution
and reports every bounded band. The combined mode (``combined`` > 0) then runs the corners of
several axes at once and a space-filling (Halton) sample of them, and gives the share
bounded. An axis is a parameter (``C.V=LOW:HIGH[:N]``), a factor multiplying the nominal
values of several parameters (``NAME=C.V1,C.V2:LOW:HIGH[:N]``), or the macro step
(``--steps``). Definitions of the verdict and of the measures: docs/robustness.md.

Runs go through the run machinery of studies (RunSpec, RunStore, execute): parallel on a
local pool or Dask, stored as they finish, resumed from ``runs.jsonl``. The verdict, the
settling time and the gain trend are pure functions of what a run stored, so the thresholds
that do not enter a run (band, drift) can change without running again.
"""

from __future__ import annotations

import copy
import itertools
import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.analysis.verdict import (  # noqa: F401 (the map's public API)
    VerdictOptions,
    measures,
    settling_time,
    suffix_max,
    trend,
    verdict,
)
from flexcosim.master.choices import ALGORITHMS, DEFAULT_ALGORITHM
from flexcosim.master.execution import Master
from flexcosim.master.extrapolation import check_order
from flexcosim.messages import one_line
from flexcosim.runs.batch import check_some_ran, execute
from flexcosim.runs.checks import (
    Limits,
    check_archive_path,
    check_output_folder,
    check_overrides,
    check_positive,
    check_verdict_options,
)
from flexcosim.runs.executor import LocalExecutor
from flexcosim.runs.replacements import checked_replacements
from flexcosim.runs.run import LOG_LINES, RunOutcome, RunRecord, RunSpec, guarded_run, spec_system
from flexcosim.runs.setup import Roles, SetupError
from flexcosim.runs.store import RunStore, content_digest, jsonable
from flexcosim.runs.tables import write_json, write_table
from flexcosim.studies.axis_checks import check_cross_rules, check_steps, integer_references
from flexcosim.studies.robustness_axes import (  # noqa: F401 (the map's public API)
    Axis,
    Bracket,
    at_position,
    band_text,
    bands,
    brackets_around,
    check_resolution,
    halton,
    integer_axis,
    narrow,
    parse_axis,
    parse_scale,
    resolved,
    step_axis,
    verdict_changes,
)
from flexcosim.system.model import ParameterValue, System
from flexcosim.system.ssp import read_system


def measure_point(spec: RunSpec, archive: bytes | None = None) -> RunOutcome:
    """Run one point of a map and measure it (the task of the run machinery's executors).

    ``spec.transient`` is the start of the final window. Never raises for a failing run: the
    failure is in the record, and the measures cover the rows recorded up to it.
    """

    record: RunRecord = {"key": spec.key, "status": "failed", "failure": None,
                         "message": "", "completed": False, "t_end": math.nan}
    result = None
    with guarded_run() as log:
        try:
            master = Master(spec_system(spec, archive), step_size=spec.step,
                            algorithm=spec.algorithm, extrapolation=spec.extrapolation)
            result = master.run(stop_time=spec.stop_time)
        except Exception as error:  # set-up errors: bad parameter, missing FMU, ...
            record.update(failure="setup", message=one_line(error))
    record["log"] = log[-LOG_LINES:]
    if result is None:
        return {"record": record, "signals": {}}
    signals: dict[str, np.ndarray] = {}
    if len(result.data) > 1:
        found, signals = measures(result.data, spec.transient, spec.roles)
        record.update(found)
        record["t_end"] = float(result.data["time"][-1])
    record["completed"] = result.error is None
    record["wall_time"] = result.wall_time
    if result.error is not None:
        record.update(failure="fmu", message=one_line(result.error))
    else:
        record["status"] = "ok"
    return {"record": record, "signals": signals}


# -- the map -----------------------------------------------------------------------------------
@dataclass
class RobustnessConfig:
    """Archives, axes, the run (step, stop time, coupling) and the verdict's thresholds."""

    archives: list[Path]
    axes: list[Axis]
    step: float | None = None
    stop_time: float | None = None
    algorithm: str = DEFAULT_ALGORITHM
    extrapolation: int = 0
    plant: str | None = None
    controller: str | None = None
    reference: str | None = None
    resolution: float = 0.02
    options: VerdictOptions = field(default_factory=VerdictOptions)
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    combined: int = 0                 # space-filling points of the combined mode (0: off)
    combined_axes: list[str] | None = None   # the axes varied together (default: all)
    limits: Limits = field(default_factory=Limits)
    #: components replaced by FMU paths or in-process objects (flexcosim.runs.replacements)
    replace: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Archive:
    """One archive as the map sees it: its base run and the nominal values of its axes."""

    name: str
    base: RunSpec
    nominal: dict[str, float]
    values: dict[str, float]  # nominal value of every scaled or varied parameter
    axes: list[Axis] = field(default_factory=list)  # the axes, integer where the FMU says so


def _start_values(system, reference: str) -> float:
    """The value a parameter has in the system: its binding, else the FMU's start value."""
    from fmpy import read_model_description

    component, _, variable = reference.partition(".")
    if component not in system.components:
        raise SetupError(f"--axis/--scale {reference}: the system has no component "
                         f"'{component}' (components: {', '.join(system.components)})")
    bound = system.components[component].parameters
    if variable in bound:
        return float(bound[variable])
    description = read_model_description(str(system.components[component].fmu))
    for scalar in description.modelVariables:
        if scalar.name == variable and scalar.start is not None:
            return float(scalar.start)
    raise SetupError(f"--axis/--scale {reference}: '{component}' has no parameter "
                     f"'{variable}' with a start value")


def _axis_ends(axis: Axis, values: dict[str, float]) -> dict[str, tuple[float, float]]:
    """The values each parameter of an axis takes at the axis' two ends."""
    if axis.kind == "scale":
        return {ref: (axis.low * values[ref], axis.high * values[ref]) for ref in axis.references}
    return {ref: (axis.low, axis.high) for ref in axis.references}


def _option(axis: Axis) -> str:
    return f"--{'scale' if axis.kind == 'scale' else 'axis'} {axis.name}={axis.low:g}:{axis.high:g}"


def _typed_axes(system: System, axes: list[Axis]) -> list[Axis]:
    """The axes, those over an Integer parameter made integer axes (their grid and bisection
    points integers; docs/robustness.md#integer-axes); Enumeration and Boolean refused."""
    typed = []
    for axis in axes:
        integers = integer_references(system, axis.references, _option(axis))
        typed.append(integer_axis(axis, integers[0], _option(axis)) if integers else axis)
    return typed


def _check_axes(system: System, axes: list[Axis], values: dict[str, float]) -> None:
    """Refuse an axis that leaves a parameter's declared range, or breaks a rule between
    parameters, before anything runs: the FMU would refuse those points at initialisation,
    and they would count as diverged (flexcosim.studies.axis_checks)."""
    for axis in axes:
        if axis.kind == "step":
            continue
        option = _option(axis)
        factor = {ref: (values[ref] if axis.kind == "scale" else 1.0) for ref in axis.references}
        check_cross_rules(system, option, ((f"{axis.name} = {v:g}",
                                            {ref: v * factor[ref] for ref in axis.references})
                                           for v in [axis.low, *axis.grid(), axis.high]))
        for reference, ends in _axis_ends(axis, values).items():
            for value in (int(v) for v in ends) if axis.integer else ends:
                try:
                    check_overrides(copy.deepcopy(system), {reference: value}, option)
                except SetupError as error:
                    problem = str(error).split(": ", 1)[-1]
                    raise SetupError(f"{option}: at its end {reference} = {value:g}, {problem}") from None


def _describe_archive(path: Path, config: RobustnessConfig) -> _Archive:

    check_archive_path(path)
    system = read_system(path)
    replacements = checked_replacements(system, config.replace)
    parameters = check_overrides(system, config.parameters, "--set")
    step = config.step if config.step is not None else system.step_size
    stop = config.stop_time if config.stop_time is not None else system.stop_time
    if step is None or not step > 0:
        raise SetupError(f"{path.name}: no macro step in the system: give --step")
    if stop is None or not stop > system.start_time:
        raise SetupError(f"{path.name}: no stop time: give --stop-time or set the DefaultExperiment")
    duration = stop - system.start_time
    window = config.options.window_for(duration)
    if not 0.0 < window <= duration:
        raise SetupError(f"--window {window:g}: must be in (0, {duration:g}] s")
    axes = _typed_axes(system, config.axes)
    for axis in axes:
        if axis.kind == "step":
            check_steps(axis.grid(), duration)
    values = {ref: _start_values(system, ref) for axis in axes for ref in axis.references}
    _check_axes(system, axes, values)
    nominal = {axis.name: (float(step) if axis.kind == "step" else 1.0 if axis.kind == "scale"
                           else values[axis.references[0]]) for axis in config.axes}
    base = RunSpec(ssp=str(path.resolve()), ssp_digest=content_digest(path),
                   algorithm=config.algorithm, step=float(step), stop_time=float(stop),
                   transient=float(stop - window), bound=float(config.options.bound),
                   roles=Roles.for_system(system, plant=config.plant,
                                          controller=config.controller,
                                          reference=config.reference),
                   parameters=tuple(sorted(parameters.items())),
                   extrapolation=check_order(config.extrapolation), replacements=replacements)
    return _Archive(path.stem, base, nominal, values, axes)


def point_spec(archive: _Archive, axis: Axis | tuple, value: float | tuple) -> RunSpec:
    """The run of one archive at one value of one axis (the others nominal), or at one
    value of each of several axes (tuples: the combined mode)."""
    axes = axis if isinstance(axis, tuple) else (axis,)
    values = value if isinstance(value, tuple) else (value,)
    spec = archive.base
    parameters = dict(archive.base.parameters)
    for one, v in zip(axes, values):
        if one.kind == "step":
            spec = replace(spec, step=float(v))
            continue
        for reference in one.references:
            parameters[reference] = (float(v) * archive.values[reference] if one.kind == "scale"
                                     else int(v) if one.integer else float(v))
    return replace(spec, parameters=tuple(sorted(parameters.items())))


@dataclass
class RobustnessResult:
    """One row per run (``runs``), one per archive and axis (``boundaries``)."""

    config: dict[str, Any]
    runs: list[dict[str, Any]]
    boundaries: list[dict[str, Any]]
    combined: list[dict[str, Any]] = field(default_factory=list)
    shares: list[dict[str, Any]] = field(default_factory=list)
    executed: int = 0
    reused: int = 0
    wall_time: float = 0.0

    def boundary(self, archive: str, axis: str) -> dict[str, Any]:
        for row in self.boundaries:
            if row["archive"] == archive and row["axis"] == axis:
                return row
        raise KeyError(f"no boundary for {archive}, {axis}")

    def to_json(self) -> dict[str, Any]:
        return jsonable({"config": self.config, "runs": self.runs,
                         "boundaries": self.boundaries, "combined": self.combined,
                         "shares": self.shares, "executed": self.executed,
                         "reused": self.reused, "wall_time": self.wall_time})


class _Runner:
    """Executes batches of points through the run machinery and keeps their rows."""

    def __init__(self, config: RobustnessConfig, store: RunStore, executor, workers,
                 progress: Callable[[float], None] | None, on_record=None) -> None:
        self.config, self.store, self.executor, self.workers = config, store, executor, workers
        self.progress, self.on_record = progress, on_record
        self.rows: list[dict[str, Any]] = []
        self.executed = self.reused = 0
        self.done = 0
        self.expected = 1

    def run(self, points: list[tuple[_Archive, Axis, float, str]]) -> list[bool]:
        """Run the points (archive, axis, value, phase); return whether each stayed bounded."""
        specs = [point_spec(a, axis, v) for a, axis, v, _ in points]

        def report(fraction: float) -> None:
            if self.progress is not None:
                self.progress(min(1.0, (self.done + fraction * len(specs)) / self.expected))

        batch = execute(specs, self.store, executor=self.executor, workers=self.workers,
                        progress=report, on_record=self.on_record, task=measure_point)
        if not self.done:  # the grid: a map whose every grid point failed to start has no result
            check_some_ran(batch.records.values(), self.store.folder)
        self.executed += batch.executed
        self.reused += batch.reused
        self.done += len(specs)
        flags = []
        for (archive, axis, value, phase), spec in zip(points, specs):
            row = self._row(archive, axis, value, phase, spec, batch.records[spec.key])
            self.rows.append(row)
            flags.append(row["verdict"] == "bounded")
        return flags

    def _row(self, archive: _Archive, axis: Axis | tuple, value: float | tuple, phase: str,
             spec: RunSpec, record: dict[str, Any]) -> dict[str, Any]:
        window = spec.stop_time - spec.transient
        judged = verdict(record, self.store.signals(spec.key), self.config.options, window)
        if isinstance(axis, tuple):  # the combined mode: one column per axis
            row = {"archive": archive.name, "algorithm": spec.algorithm, "point": phase,
                   **{a.name: float(v) for a, v in zip(axis, value)}}
        else:
            row = {"archive": archive.name, "axis": axis.name, "value": float(value),
                   "phase": phase}
        row["verdict"] = judged["verdict"]
        for name in ("rms_e", "max_abs_e_window", "max_abs_tau_applied", "max_abs_u",
                     "max_theta_hat"):
            row[name] = _number(record.get(name))
        row.update({k: judged[k] for k in ("theta_hat_trend", "gain_drift", "settling_time",
                                           "late_recovery")})
        row.update(t_end=_number(record.get("t_end")), wall_time=_number(record.get("wall_time")),
                   message=record.get("message", ""), key=spec.key)
        return row


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def _rounds_needed(axis: Axis, resolution: float) -> int:
    grid = axis.grid()
    if len(grid) < 2:
        return 0
    widest = max(abs(axis.position(b) - axis.position(a)) for a, b in itertools.pairwise(grid))
    return max(0, math.ceil(math.log2(widest / resolution))) if widest > resolution else 0


def _grid_points(archives: list[_Archive], axes: list[Axis]) -> list[tuple]:
    points = []
    for archive in archives:
        for axis in axes:
            values = sorted(set(axis.grid()) | {archive.nominal[axis.name]})
            points += [(archive, axis, v, "grid") for v in values]
    return points


def _bisect(runner: _Runner, brackets: dict[tuple[int, str, str], tuple], resolution: float) -> None:
    """Bisect every open bracket in rounds (one batch per round, all brackets together)."""
    while True:
        open_ = {k: b for k, b in brackets.items() if not resolved(b[2], b[1], resolution)}
        if not open_:
            return
        points = [(a, axis, axis.midpoint(br.bounded, br.diverged), "bisection")
                  for a, axis, br in open_.values()]
        for key, flag, point in zip(open_, runner.run(points), points):
            archive, axis, bracket = brackets[key]
            brackets[key] = (archive, axis, narrow(bracket, point[2], flag))


def run_robustness(config: RobustnessConfig, out: Path | None = None, executor=None,
                   workers: int | None = None,
                   progress: Callable[[float], None] | None = None,
                   on_record: Callable[[RunSpec, RunRecord], None] | None = None
                   ) -> RobustnessResult:
    """Run (or resume, from ``out``/runs.jsonl) the maps and locate every boundary.

    ``progress``: called with the done fraction; ``on_record``: with each new run's spec and
    record (as flexcosim.runs.batch.execute does). Without ``executor``, one local pool of
    ``workers`` serves every round (the grid, each bisection round, the combined points),
    so that its workers start once and keep their loaded FMUs."""
    if executor is not None:
        return _run_robustness(config, out, executor, workers, progress, on_record)
    with LocalExecutor(workers) as own:
        return _run_robustness(config, out, own, workers, progress, on_record)


def _run_robustness(config: RobustnessConfig, out: Path | None, executor, workers: int | None,
                    progress: Callable[[float], None] | None,
                    on_record: Callable[[RunSpec, RunRecord], None] | None
                    ) -> RobustnessResult:
    start = wallclock.perf_counter()
    _check(config)
    check_output_folder(out)
    archives = [_describe_archive(Path(p), config) for p in config.archives]
    config = replace(config, axes=_same_axes(archives))
    runner = _Runner(config, RunStore(out, kind="robustness"), executor, workers, progress, on_record)
    points = _grid_points(archives, config.axes)
    config.limits.check_runs(len(points), "the grid of the axes")
    config.limits.check_steps(point_spec(a, axis, v) for a, axis, v, _ in points)
    n_combined = len(archives) * (2 ** len(_combined_names(config)) + config.combined
                                  if config.combined else 0)
    runner.expected = len(points) + sum(2 * _rounds_needed(axis, config.resolution)
                                        for axis in config.axes) * len(archives) + n_combined
    runner.run(points)
    brackets = {(i, axis.name, j): (archive, axis, bracket)
                for i, archive in enumerate(archives) for axis in config.axes
                for j, bracket in enumerate(verdict_changes(*_tested(runner.rows, archive, axis)))}
    runner.expected = len(points) + n_combined + sum(  # every change of verdict is bisected
        _rounds_needed(axis, config.resolution) for _, axis, _ in brackets.values())
    _bisect(runner, brackets, config.resolution)
    boundaries = [_boundary_row(archive, axis, *_tested(runner.rows, archive, axis), config)
                  for archive in archives for axis in config.axes]
    map_rows = list(runner.rows)
    combined, shares = _combined(runner, archives, config)
    described = {"archives": [str(p) for p in config.archives],
                 "axes": [{"name": a.name, "kind": a.kind, "references": list(a.references),
                           "low": a.low, "high": a.high, "points": a.points,
                           "geometric": a.geometric, "integer": a.integer}
                          for a in config.axes],
                 "combined": config.combined, "combined_axes": _combined_names(config),
                 "algorithm": config.algorithm, "resolution": config.resolution,
                 "bound": config.options.bound, "window": config.options.window,
                 "band": config.options.band, "drift": config.options.drift,
                 "parameters": dict(archives[0].base.parameters)}
    if progress is not None:
        progress(1.0)
    return RobustnessResult(described, map_rows, boundaries, combined, shares, runner.executed,
                            runner.reused, wallclock.perf_counter() - start)


def _same_axes(archives: list[_Archive]) -> list[Axis]:
    """The typed axes, the same in every archive (an axis Integer in one FMU and Real in
    another would be mapped over different values)."""
    for archive in archives[1:]:
        for mine, first in zip(archive.axes, archives[0].axes):
            if mine.integer != first.integer:
                names = (archive.name, archives[0].name)
                integer, real = names if mine.integer else names[::-1]
                raise SetupError(f"{_option(first)}: Integer in {integer} and Real in {real}; "
                                 "map them apart")
    return archives[0].axes


def _tested(rows: list[dict[str, Any]], archive: _Archive, axis: Axis) -> tuple[list, list]:
    """(values, bounded flags) of every run of one archive on one axis so far."""
    mine = [r for r in rows if r.get("axis") == axis.name and r["archive"] == archive.name]
    return [r["value"] for r in mine], [r["verdict"] == "bounded" for r in mine]


def _combined_names(config: RobustnessConfig) -> list[str]:
    if not config.combined:
        return []
    return list(config.combined_axes or [a.name for a in config.axes])


def combined_points(axes: list[Axis], count: int) -> list[tuple[str, tuple[float, ...]]]:
    """(label, values) of the combined mode: every corner of the axes' box, then ``count``
    points of a Halton sample of it (in log along a log-spaced axis)."""
    corners = itertools.product(*[(a.low, a.high) for a in axes])
    points = [(f"corner {i + 1}", tuple(float(v) for v in c)) for i, c in enumerate(corners)]
    points += [(f"sample {i + 1}", tuple(at_position(a, x) for a, x in zip(axes, p)))
               for i, p in enumerate(halton(count, len(axes)))]
    return points


def _combined(runner: _Runner, archives: list[_Archive], config: RobustnessConfig
              ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run the combined mode; its rows and the share bounded per archive (and scheme)."""
    names = _combined_names(config)
    if not names:
        return [], []
    axes = tuple(_axis(config, name) for name in names)
    points = [(archive, axes, values, label) for archive in archives
              for label, values in combined_points(list(axes), config.combined)]
    first = len(runner.rows)
    runner.run(points)
    rows = runner.rows[first:]
    shares = []
    for archive in archives:
        mine = [r for r in rows if r["archive"] == archive.name]
        bounded = sum(r["verdict"] == "bounded" for r in mine)
        shares.append({"archive": archive.name, "algorithm": config.algorithm,
                       "axes": " x ".join(names), "points": len(mine), "bounded": bounded,
                       "share": bounded / len(mine) if mine else math.nan})
    return rows, shares


def _check(config: RobustnessConfig) -> None:
    if not config.archives:
        raise SetupError("no archives: give one .ssp per controller variant")
    if not config.axes:
        raise SetupError("no axes: give --axis, --scale or --steps")
    names = [a.name for a in config.axes]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise SetupError(f"an axis is given twice: {', '.join(twice)}")
    if config.algorithm not in ALGORITHMS:
        raise SetupError(f"unknown algorithm '{config.algorithm}'")
    check_resolution(config.axes, config.resolution)
    check_verdict_options(config.options)
    check_positive(config.step, "--step")
    check_positive(config.stop_time, "--stop-time")
    if config.combined < 0:
        raise SetupError(f"--combined {config.combined}: must be >= 0 (points of the sample)")
    combined = _combined_names(config)
    unknown = [name for name in combined if name not in names]
    if unknown:
        raise SetupError(f"--combined-axes {', '.join(unknown)}: not axes of the map "
                         f"(axes: {', '.join(names)})")
    if combined and len(combined) < 2:
        raise SetupError(f"--combined {config.combined}: needs two or more axes to vary together")
    stems = [Path(p).stem for p in config.archives]
    if len(set(stems)) != len(stems):
        raise SetupError("two archives have the same name: give each variant its own file name")
    _check_run_count(config, combined)


def _check_run_count(config: RobustnessConfig, combined: list[str]) -> None:
    """The runs of the map counted arithmetically, at least each axis' N grid points and the
    corners and sample of --combined per archive, and refused above --max-runs before any
    grid is built (a grid of 1e9 points took minutes and gigabytes only to be refused)."""
    grid = sum(len(set(a.values)) if a.values is not None else a.points for a in config.axes)
    together = (2 ** len(combined) + config.combined) if combined else 0
    what = "the grid of the axes" + (" and --combined" if together else "")
    config.limits.check_runs(len(config.archives) * (grid + together), what)


def _axis(config: RobustnessConfig, name: str) -> Axis:
    return next(a for a in config.axes if a.name == name)


def _boundary_row(archive: _Archive, axis: Axis, values: list[float], bounded: list[bool],
                  config: RobustnessConfig) -> dict[str, Any]:
    """One row of boundaries.csv: the bounded band that contains the nominal point (its ends
    and brackets), how many other bounded bands there are (``islands``) and all of them."""
    nominal = archive.nominal[axis.name]
    found = bands(axis, values, bounded)
    row: dict[str, Any] = {"archive": archive.name, "axis": axis.name, "nominal": nominal,
                           "tested_low": axis.low, "tested_high": axis.high,
                           "log_spaced": axis.geometric, "algorithm": config.algorithm}
    home = next((b for b in found if b["lower_bounded"] <= nominal <= b["upper_bounded"]), None)
    row["nominal_bounded"] = home is not None
    for side in ("lower", "upper"):
        for key in (side, f"{side}_bounded", f"{side}_diverged"):
            row[key] = home[key] if home is not None else None
    row["islands"] = len(found) - (1 if home is not None else 0)
    row["bands"] = "; ".join(band_text(b) for b in found) or "none"
    row["resolution"] = config.resolution
    return row


def write_results(result: RobustnessResult, out: Path) -> list[Path]:
    """robustness.csv (one row per run), boundaries.csv and robustness.json into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_table(result.runs, out / "robustness.csv"),
             write_table(result.boundaries, out / "boundaries.csv")]
    if result.combined:
        paths += [write_table(result.combined, out / "combined.csv"),
                  write_table(result.shares, out / "combined-shares.csv")]
    return [*paths, write_json(result.to_json(), out / "robustness.json")]


def _interval_text(row: dict[str, Any]) -> str:
    if not row["nominal_bounded"]:
        return "diverged at the nominal point"
    ends = []
    for side in ("lower", "upper"):
        if row[f"{side}_diverged"] is None:
            ends.append(f"{row[side]:.4g} (end of range)")
        else:
            ends.append(f"{row[side]:.4g}")
    return f"bounded over [{ends[0]}, {ends[1]}]"


def summary_lines(result: RobustnessResult) -> list[str]:
    """A line per archive and axis, then the counts."""
    lines = [f"{row['archive']}, {row['axis']}{' (log)' if row['log_spaced'] else ''}: "
             f"{_interval_text(row)}"
             + (f"; every bounded band: {row['bands']}" if row["islands"] else "")
             for row in result.boundaries]
    lines += [f"{share['archive']} ({share['algorithm']}), {share['axes']} together: "
              f"{share['bounded']} of {share['points']} points bounded" for share in result.shares]
    diverged = sum(r["verdict"] == "diverged" for r in result.runs)
    drifting = sum(bool(r["gain_drift"]) for r in result.runs)
    lines.append(f"{len(result.runs)} runs ({diverged} diverged, {drifting} with a drifting "
                 f"gain); {result.executed} executed, {result.reused} reused from runs.jsonl")
    return lines
