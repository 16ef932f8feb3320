"""Robustness maps: where each controller variant stays bounded, one axis at a time.

``flexcosim robustness A.ssp B.ssp --axis plant.m_tip=0:0.2 --scale actuator=plant.tau_min,
plant.tau_max:0.1:1 --steps 0.001 0.05`` runs every archive (one controller variant each) at
the points of every axis, the other parameters at the archive's nominal values, then bisects
the boundary between bounded and diverged on each side of the nominal point to a stated
resolution. An axis is a parameter (``C.V=LOW:HIGH[:N]``), a factor multiplying the nominal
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

from orchestrator.checks import check_overrides
from orchestrator.coupling import ALGORITHMS
from orchestrator.extrapolation import check_order
from orchestrator.messages import one_line
from orchestrator.robustness_axes import (  # noqa: F401 (the map's public API)
    Axis,
    Bracket,
    brackets_around,
    narrow,
    parse_axis,
    parse_scale,
    resolved,
    step_axis,
)
from orchestrator.robustness_verdict import (  # noqa: F401 (the map's public API)
    VerdictOptions,
    measures,
    settling_time,
    suffix_max,
    trend,
    verdict,
)
from orchestrator.runs import (
    Roles,
    RunSpec,
    RunStore,
    SetupError,
    content_digest,
    execute,
    jsonable,
    write_json,
    write_table,
)
from orchestrator.system import ParameterValue, System


def measure_point(spec: RunSpec, archive: bytes | None = None) -> dict[str, Any]:
    """Run one point of a map and measure it (the task of the run machinery's executors).

    ``spec.transient`` is the start of the final window. Never raises for a failing run: the
    failure is in the record, and the measures cover the rows recorded up to it.
    """
    from orchestrator.master import Master
    from orchestrator.runs import LOG_LINES, guarded_run, spec_system

    record: dict[str, Any] = {"key": spec.key, "status": "failed", "failure": None,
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
    algorithm: str = "gauss-seidel"
    extrapolation: int = 0
    plant: str | None = None
    controller: str | None = None
    reference: str | None = None
    resolution: float = 0.02
    options: VerdictOptions = field(default_factory=VerdictOptions)
    parameters: dict[str, ParameterValue] = field(default_factory=dict)


@dataclass
class _Archive:
    """One archive as the map sees it: its base run and the nominal values of its axes."""

    name: str
    base: RunSpec
    nominal: dict[str, float]
    values: dict[str, float]  # nominal value of every scaled or varied parameter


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


def _check_axes(system: System, config: RobustnessConfig, values: dict[str, float]) -> None:
    """Refuse an axis that leaves a parameter's declared range before anything runs: the FMU
    would refuse those points at initialisation, and they would count as diverged."""
    for axis in config.axes:
        if axis.kind == "step":
            continue
        option = f"--{'scale' if axis.kind == 'scale' else 'axis'} {axis.name}={axis.low:g}:{axis.high:g}"
        for reference, ends in _axis_ends(axis, values).items():
            for value in ends:
                try:
                    check_overrides(copy.deepcopy(system), {reference: value}, option)
                except SetupError as error:
                    problem = str(error).split(": ", 1)[-1]
                    raise SetupError(f"{option}: at its end {reference} = {value:g}, {problem}") from None


def _describe_archive(path: Path, config: RobustnessConfig) -> _Archive:
    from orchestrator.ssp import read_system

    if not path.exists():
        raise SetupError(f"{path}: no such file or folder")
    system = read_system(path)
    parameters = check_overrides(system, config.parameters, "--set")
    step = config.step if config.step is not None else system.step_size
    stop = config.stop_time if config.stop_time is not None else system.stop_time
    if step is None or not step > 0:
        raise SetupError(f"{path.name}: no step: give --step or set it in the system")
    if stop is None or not stop > system.start_time:
        raise SetupError(f"{path.name}: no stop time: give --stop-time or set the DefaultExperiment")
    duration = stop - system.start_time
    window = config.options.window_for(duration)
    if not 0.0 < window <= duration:
        raise SetupError(f"--window {window:g}: must be in (0, {duration:g}] s")
    values = {ref: _start_values(system, ref) for axis in config.axes for ref in axis.references}
    _check_axes(system, config, values)
    nominal = {axis.name: (float(step) if axis.kind == "step" else 1.0 if axis.kind == "scale"
                           else values[axis.references[0]]) for axis in config.axes}
    base = RunSpec(ssp=str(path.resolve()), ssp_digest=content_digest(path),
                   algorithm=config.algorithm, step=float(step), stop_time=float(stop),
                   transient=float(stop - window), bound=float(config.options.bound),
                   roles=Roles.for_system(system, plant=config.plant,
                                          controller=config.controller,
                                          reference=config.reference),
                   parameters=tuple(sorted(parameters.items())),
                   extrapolation=check_order(config.extrapolation))
    return _Archive(path.stem, base, nominal, values)


def point_spec(archive: _Archive, axis: Axis, value: float) -> RunSpec:
    """The run of one archive at one value of one axis (the others nominal)."""
    if axis.kind == "step":
        return replace(archive.base, step=float(value))
    parameters = dict(archive.base.parameters)
    for reference in axis.references:
        parameters[reference] = (float(value) * archive.values[reference] if axis.kind == "scale"
                                 else float(value))
    return replace(archive.base, parameters=tuple(sorted(parameters.items())))


@dataclass
class RobustnessResult:
    """One row per run (``runs``), one per archive and axis (``boundaries``)."""

    config: dict[str, Any]
    runs: list[dict[str, Any]]
    boundaries: list[dict[str, Any]]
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
                         "boundaries": self.boundaries, "executed": self.executed,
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
        self.executed += batch.executed
        self.reused += batch.reused
        self.done += len(specs)
        flags = []
        for (archive, axis, value, phase), spec in zip(points, specs):
            row = self._row(archive, axis, value, phase, spec, batch.records[spec.key])
            self.rows.append(row)
            flags.append(row["verdict"] == "bounded")
        return flags

    def _row(self, archive: _Archive, axis: Axis, value: float, phase: str, spec: RunSpec,
             record: dict[str, Any]) -> dict[str, Any]:
        window = spec.stop_time - spec.transient
        judged = verdict(record, self.store.signals(spec.key), self.config.options, window)
        row = {"archive": archive.name, "axis": axis.name, "value": float(value), "phase": phase,
               "verdict": judged["verdict"]}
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
                   on_record: Callable[[RunSpec, dict[str, Any]], None] | None = None
                   ) -> RobustnessResult:
    """Run (or resume, from ``out``/runs.jsonl) the maps and locate every boundary.

    ``progress``: called with the done fraction; ``on_record``: with each new run's spec and
    record (as orchestrator.runs.execute does)."""
    from orchestrator.checks import Limits, check_output_folder

    start = wallclock.perf_counter()
    _check(config)
    check_output_folder(out)
    archives = [_describe_archive(Path(p), config) for p in config.archives]
    runner = _Runner(config, RunStore(out), executor, workers, progress, on_record)
    points = _grid_points(archives, config.axes)
    Limits().check_runs(len(points), "the grid of the axes")
    Limits().check_steps(point_spec(a, axis, v) for a, axis, v, _ in points)
    runner.expected = len(points) + sum(2 * _rounds_needed(axis, config.resolution)
                                        for axis in config.axes) * len(archives)
    flags = runner.run(points)
    found: dict[tuple[int, str], dict[str, Any]] = {}
    for i, archive in enumerate(archives):
        for axis in config.axes:
            pairs = [(p[2], f) for p, f in zip(points, flags) if p[0] is archive and p[1] is axis]
            found[(i, axis.name)] = brackets_around([v for v, _ in pairs], [f for _, f in pairs],
                                                    archive.nominal[axis.name])
    brackets = {(i, name, side): (archives[i], _axis(config, name), info[side])
                for (i, name), info in found.items() for side in ("lower", "upper")
                if info[side] is not None}
    _bisect(runner, brackets, config.resolution)
    boundaries = [_boundary_row(archives[i], _axis(config, name), info, brackets, i, config)
                  for (i, name), info in found.items()]
    described = {"archives": [str(p) for p in config.archives],
                 "axes": [{"name": a.name, "kind": a.kind, "references": list(a.references),
                           "low": a.low, "high": a.high, "points": a.points,
                           "geometric": a.geometric} for a in config.axes],
                 "algorithm": config.algorithm, "resolution": config.resolution,
                 "bound": config.options.bound, "window": config.options.window,
                 "band": config.options.band, "drift": config.options.drift,
                 "parameters": dict(archives[0].base.parameters)}
    if progress is not None:
        progress(1.0)
    return RobustnessResult(described, runner.rows, boundaries, runner.executed, runner.reused,
                            wallclock.perf_counter() - start)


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
    if not 0.0 < config.resolution < 1.0:
        raise SetupError(f"--resolution {config.resolution:g}: must be in (0, 1), a fraction of "
                         "the axis span")
    stems = [Path(p).stem for p in config.archives]
    if len(set(stems)) != len(stems):
        raise SetupError("two archives have the same name: give each variant its own file name")


def _axis(config: RobustnessConfig, name: str) -> Axis:
    return next(a for a in config.axes if a.name == name)


def _boundary_row(archive: _Archive, axis: Axis, info: dict[str, Any], brackets: dict,
                  index: int, config: RobustnessConfig) -> dict[str, Any]:
    """One row of boundaries.csv: the bounded interval around the nominal point."""
    row: dict[str, Any] = {"archive": archive.name, "axis": axis.name,
                           "nominal": archive.nominal[axis.name], "tested_low": axis.low,
                           "tested_high": axis.high,
                           "nominal_bounded": bool(info["nominal_bounded"])}
    for side, end in (("lower", "low_end"), ("upper", "high_end")):
        bracket = brackets.get((index, axis.name, side))
        if bracket is not None:
            bracket = bracket[2]
            row[f"{side}_bounded"], row[f"{side}_diverged"] = bracket.bounded, bracket.diverged
            row[side] = axis.midpoint(bracket.bounded, bracket.diverged)
        else:  # bounded to the end of the tested range (or nothing bounded at all)
            row[f"{side}_bounded"], row[f"{side}_diverged"] = info[end], None
            row[side] = info[end]
    row["islands"] = info["islands"]
    row["resolution"] = config.resolution
    return row


def write_results(result: RobustnessResult, out: Path) -> list[Path]:
    """robustness.csv (one row per run), boundaries.csv and robustness.json into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_table(result.runs, out / "robustness.csv"),
             write_table(result.boundaries, out / "boundaries.csv")]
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
    lines = [f"{row['archive']}, {row['axis']}: {_interval_text(row)}"
             + (f", {row['islands']} bounded point(s) beyond" if row["islands"] else "")
             for row in result.boundaries]
    diverged = sum(r["verdict"] == "diverged" for r in result.runs)
    drifting = sum(bool(r["gain_drift"]) for r in result.runs)
    lines.append(f"{len(result.runs)} runs ({diverged} diverged, {drifting} with a drifting "
                 f"gain); {result.executed} executed, {result.reused} reused from runs.jsonl")
    return lines
