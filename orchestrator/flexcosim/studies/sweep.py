"""Parameter sweeps: Monte Carlo (or grid) robustness studies of one SSP system.

``flexcosim sweep SSP --vary plant.m_tip=0:0.1 --vary plant.EI=1.5:2.5 --samples 50 --seed 1``
runs the system once per sample of the varied parameters (what the controller does not know:
payload mass, stiffness, disturbance amplitude, saturation bounds) and measures every run as
a study does (flexcosim.runs): the control measures, boundedness, the largest adaptive gain
and applied torque, and the wall time.

Variations (``--vary NAME=SPEC``, NAME a ``component.variable`` or ``step``, the macro step):

- ``LOW:HIGH``: a range. A Real variable (the type is read from the FMU) draws uniformly in
  [LOW, HIGH]; an Integer or Enumeration one draws integers in [LOW, HIGH] inclusive. A grid
  takes ``levels`` evenly spaced values (integers: the distinct rounded ones).
- ``V1,V2,...``: a discrete set. Monte Carlo draws one of them with equal probability; a grid
  takes them all.

Every value of a set and both ends of a range are checked before anything runs, as ``--set``
values are: the type, and the [min, max] the FMU declares.

Samples are drawn with ``numpy.random.default_rng(seed)``, one variation after the other for
each sample, so the same seed gives the same samples and the same run keys: a sweep resumes
from its runs.jsonl as a study does. Failed runs are recorded with their message; the summary
statistics are over every run, with the counts of bounded and diverged runs.
"""

from __future__ import annotations

import itertools
import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.analysis.metrics import METRIC_UNITS
from flexcosim.master.choices import ALGORITHMS, DEFAULT_ALGORITHM
from flexcosim.master.extrapolation import check_order
from flexcosim.runs.batch import execute_stored
from flexcosim.runs.checks import (
    Limits,
    check_output_folder,
    check_overrides,
    check_positive,
    read_archive,
    run_window,
    step_multiple,
)
from flexcosim.runs.replacements import checked_replacements
from flexcosim.runs.run import RunRecord, RunSpec
from flexcosim.runs.setup import Roles, SetupError
from flexcosim.runs.store import content_digest, jsonable, metric_columns, nan_if_none
from flexcosim.runs.tables import write_json, write_table
from flexcosim.studies.axis_checks import check_settings_rules
from flexcosim.system.model import ParameterValue, System, declared_range, parse_value, range_text
from flexcosim.system.settings import SettingError, number_text, settable_variable
from flexcosim.system.ssp import fmu_variables

#: The name of the macro step as a sweep axis (``--vary step=1e-3,2e-3``).
STEP_AXIS = "step"

#: Measures of every run besides the control metrics (flexcosim.runs.run.run_measures).
EXTRA_MEASURES = ("max_theta_hat", "theta_hat_trend", "max_abs_tau_applied")


@dataclass(frozen=True)
class Variation:
    """One varied parameter: a range [low, high] or a set of values.

    ``integer``: the range draws integers (the variable is an Integer or an Enumeration in
    its FMU; :func:`typed_variation` sets it from the archive).
    """

    reference: str
    low: float | None = None
    high: float | None = None
    values: tuple[ParameterValue, ...] | None = None
    integer: bool = False

    def draw(self, rng: np.random.Generator) -> ParameterValue:
        """One Monte Carlo sample."""
        if self.values is not None:
            return self.values[int(rng.integers(len(self.values)))]
        assert self.low is not None and self.high is not None
        if self.integer:
            return int(rng.integers(math.ceil(self.low), math.floor(self.high) + 1))
        return float(rng.uniform(self.low, self.high))

    def count(self, levels: int) -> int:
        """How many grid values :meth:`levels` gives, without computing them."""
        if self.values is not None:
            return len(self.values)
        assert self.low is not None and self.high is not None
        if self.integer:
            return min(levels, math.floor(self.high) - math.ceil(self.low) + 1)
        return levels

    def levels(self, count: int) -> list[ParameterValue]:
        """The grid values: all of a set, or ``count`` evenly spaced over a range."""
        if self.values is not None:
            return list(self.values)
        assert self.low is not None and self.high is not None
        low, high = (math.ceil(self.low), math.floor(self.high)) if self.integer \
            else (self.low, self.high)
        points = np.linspace(low, high, count) if count > 1 else np.array([low])
        if self.integer:
            return sorted({round(float(p)) for p in points})
        return [float(p) for p in points]


def parse_variation(text: str) -> Variation:
    """``NAME=LOW:HIGH`` or ``NAME=V1,V2,...`` (NAME: ``component.variable`` or ``step``)."""
    reference, sep, spec = text.partition("=")
    reference, spec = reference.strip(), spec.strip()
    if not sep or ("." not in reference and reference != STEP_AXIS) or not spec:
        raise SetupError(f"--vary {text}: expected component.variable=LOW:HIGH, "
                         "component.variable=V1,V2,... or step=...")
    if ":" in spec:
        low_text, _, high_text = spec.partition(":")
        try:
            low, high = number_text(low_text.strip()), number_text(high_text.strip())
        except ValueError:
            raise SetupError(f"--vary {text}: LOW and HIGH must be numbers") from None
        if not (math.isfinite(low) and math.isfinite(high)) or high < low:
            raise SetupError(f"--vary {text}: need finite LOW <= HIGH")
        return Variation(reference, low, high)
    values = tuple(parse_value(v.strip()) for v in spec.split(",") if v.strip())
    if not values:
        raise SetupError(f"--vary {text}: no values")
    return Variation(reference, values=values)


def typed_variation(variation: Variation, system: System) -> Variation:
    """The variation with its range typed after the FMU variable: Real ranges stay real,
    Integer and Enumeration ranges draw integers; Boolean and String take value sets only."""
    if variation.values is not None or variation.reference == STEP_AXIS:
        return variation

    try:
        declared = settable_variable(system, variation.reference, f"--vary {variation.reference}="
                                     f"{variation.low:g}:{variation.high:g}")
    except SettingError as error:
        raise SetupError(str(error)) from None
    if declared.type in ("Boolean", "String"):
        raise SetupError(f"--vary {variation.reference}={variation.low:g}:{variation.high:g}: "
                         f"the variable is {declared.type}, give a set of values V1,V2,...")
    integer = declared.type in ("Integer", "Enumeration")
    if integer and math.floor(variation.high) < math.ceil(variation.low):
        raise SetupError(f"--vary {variation.reference}={variation.low:g}:{variation.high:g}: "
                         f"the variable is {declared.type} and the range holds no integer")
    return replace(variation, integer=integer)


def check_variation(variation: Variation, system: System) -> None:
    """Every value of a set, and both ends of a range, checked as ``--set`` values are
    (flexcosim.runs.checks.check_overrides); a range that leaves the FMU's declared [min, max]
    is refused in one line naming it and the declared range."""
    if variation.reference == STEP_AXIS:
        return
    if variation.values is not None:
        for value in variation.values:
            check_overrides(system, {variation.reference: value}, "--vary")
        return
    assert variation.low is not None and variation.high is not None
    ends = (math.ceil(variation.low), math.floor(variation.high)) if variation.integer \
        else (variation.low, variation.high)

    component, _, name = variation.reference.partition(".")
    low, high = declared_range(fmu_variables(system.components[component].fmu)[name])
    if not (low <= ends[0] and ends[1] <= high):
        raise SetupError(f"--vary {variation.reference}={variation.low:g}:{variation.high:g}: the "
                         f"range leaves the one its FMU declares for {name} ({range_text(low, high)})")
    check_overrides(system, {variation.reference: ends[0]}, "--vary")


@dataclass
class SweepConfig:
    """A sweep: the varied parameters, the sampling (``samples`` or ``levels``), the run."""

    ssp: Path
    variations: list[Variation]
    samples: int | None = None
    seed: int = 0
    levels: int | None = None
    algorithm: str = DEFAULT_ALGORITHM
    step: float | None = None
    stop_time: float | None = None
    extrapolation: int = 0
    controller: str | None = None
    controller_step: float | None = None
    transient: float | None = None
    bound: float = 1.0
    analysis_dt: float = 1e-3
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    plant: str | None = None
    reference: str | None = None
    limits: Limits = field(default_factory=Limits)
    out: Path | None = None
    #: components replaced by FMU paths or in-process objects (flexcosim.runs.replacements)
    replace: dict[str, Any] = field(default_factory=dict)


def sample_points(config: SweepConfig) -> list[dict[str, ParameterValue]]:
    """The parameter values of every run, in run order (reproducible from the seed).

    The number of runs is checked against ``config.limits`` before any point is made."""
    if not config.variations:
        raise SetupError("nothing to vary: give --vary component.variable=LOW:HIGH")
    names = [v.reference for v in config.variations]
    if len(set(names)) != len(names):
        repeated = next(n for n in names if names.count(n) > 1)
        raise SetupError(f"--vary {repeated}: varied twice")
    if (config.samples is None) == (config.levels is None):
        raise SetupError("give either --samples N (Monte Carlo) or --grid K (levels per range)")
    if config.samples is not None:
        if config.samples < 1:
            raise SetupError(f"--samples {config.samples}: must be at least 1")
        if config.seed < 0:
            raise SetupError(f"--seed {config.seed}: must be an integer >= 0")
        config.limits.check_runs(config.samples, f"--samples {config.samples}")
        rng = np.random.default_rng(config.seed)
        return [{v.reference: v.draw(rng) for v in config.variations}
                for _ in range(config.samples)]
    if config.levels < 1:
        raise SetupError(f"--grid {config.levels}: must be at least 1")
    config.limits.check_runs(math.prod(v.count(config.levels) for v in config.variations),
                             f"--grid {config.levels} over {len(names)} varied parameters")
    axes = [v.levels(config.levels) for v in config.variations]
    return [dict(zip(names, combination)) for combination in itertools.product(*axes)]


def _statistics(values: list[float]) -> dict[str, float]:
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if len(finite) == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "min": math.nan, "p5": math.nan,
                "median": math.nan, "p95": math.nan, "max": math.nan}
    return {"n": len(finite), "mean": float(finite.mean()),
            "std": float(finite.std(ddof=1)) if len(finite) > 1 else 0.0,
            "min": float(finite.min()), "p5": float(np.percentile(finite, 5)),
            "median": float(np.median(finite)), "p95": float(np.percentile(finite, 95)),
            "max": float(finite.max())}


@dataclass
class SweepResult:
    """Per-run rows, summary statistics over every run, the shares and the counts."""

    config: dict[str, Any]
    runs: list[dict[str, Any]]
    summary: dict[str, dict[str, float]]
    converged_share: float
    settled_share: float
    executed: int = 0
    reused: int = 0
    wall_time: float = 0.0
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def varied(self) -> list[str]:
        return [v["reference"] for v in self.config["variations"]]

    def to_json(self) -> dict[str, Any]:
        return jsonable({"config": self.config, "runs": self.runs, "summary": self.summary,
                          "converged_share": self.converged_share,
                          "settled_share": self.settled_share, "counts": self.counts,
                          "executed": self.executed, "reused": self.reused,
                          "wall_time": self.wall_time})


@dataclass
class SweepPlan:
    """The sweep's points and their run specs, in run order, and the common settings."""

    points: list[dict[str, ParameterValue]]
    specs: list[RunSpec]
    described: dict[str, Any]


def plan_sweep(config: SweepConfig) -> SweepPlan:
    """Check everything (options, archive, sizes) and lay out every run; SetupError (one line)."""
    if config.algorithm not in ALGORITHMS:
        raise SetupError(f"--algorithm {config.algorithm}: unknown, choose "
                         f"{' or '.join(ALGORITHMS)}")
    check_positive(config.step, "--step")
    check_positive(config.controller_step, "--controller-step")
    check_positive(config.analysis_dt, "the analysis grid step")
    check_output_folder(config.out)
    system = read_archive(config.ssp)
    replacements = checked_replacements(system, config.replace)
    parameters = check_overrides(system, config.parameters, "--set")
    check_settings_rules(system, parameters)
    variations = [typed_variation(v, system) for v in config.variations]
    config = replace(config, variations=variations, parameters=parameters)
    points = sample_points(config)
    for variation in variations:
        check_variation(variation, system)
    roles = Roles.for_system(system, plant=config.plant, controller=config.controller,
                             reference=config.reference)
    stop_time, transient = run_window(system, config.stop_time, config.transient, config.bound)
    step = config.step if config.step is not None else system.step_size
    if step is None:
        raise SetupError("no step: give --step (the archive has no base step)")
    path = Path(config.ssp)
    base = RunSpec(ssp=str(path.resolve()), ssp_digest=content_digest(path, exclude=config.out),
                   algorithm=config.algorithm, step=float(step), stop_time=stop_time,
                   transient=transient, bound=float(config.bound),
                   analysis_dt=float(config.analysis_dt), roles=roles,
                   extrapolation=check_order(config.extrapolation), replacements=replacements)
    specs = [_point_spec(base, config, point, stop_time - system.start_time) for point in points]
    config.limits.check_steps(specs)
    described = {
        "ssp": str(config.ssp), "variations": [
            {"reference": v.reference, "low": v.low, "high": v.high,
             "values": list(v.values) if v.values is not None else None, "integer": v.integer}
            for v in variations],
        "samples": config.samples, "seed": config.seed, "levels": config.levels,
        "algorithm": config.algorithm, "step": float(step), "stop_time": stop_time,
        "controller_step": config.controller_step, "transient": transient,
        "bound": config.bound, "analysis_dt": config.analysis_dt,
        "parameters": dict(config.parameters), "roles": vars(roles)}
    return SweepPlan(points, specs, described)


def _point_spec(base: RunSpec, config: SweepConfig, point: dict[str, ParameterValue],
                span: float) -> RunSpec:
    """The spec of one sample: its parameters, and its step when the step is an axis."""
    step = float(point.get(STEP_AXIS, base.step))
    check_positive(step, f"--vary {STEP_AXIS}")
    if step > span:
        raise SetupError(f"step {step:g} s: longer than the run ({span:g} s)")
    multiple = None
    if config.controller_step is not None:
        if config.controller_step > span:
            raise SetupError(f"--controller-step {config.controller_step:g}: longer than the "
                             f"run ({span:g} s); the controller would never sample")
        multiple = step_multiple(config.controller_step, step,
                                 f"--controller-step {config.controller_step:g}")
    parameters = dict(config.parameters)
    parameters.update({k: v for k, v in point.items() if k != STEP_AXIS})
    return replace(base, step=step, controller_multiple=multiple,
                   parameters=tuple(sorted(parameters.items())))


def diverged(record: dict[str, Any]) -> bool:
    """A run that left the bound or blew up while running (not one refused at set-up)."""
    if record.get("failure") == "unbounded":
        return True
    t_end = record.get("t_end")
    return record.get("failure") == "fmu" and t_end is not None and math.isfinite(t_end) \
        and t_end > 0.0


def _row(index: int, point: dict[str, ParameterValue], spec: RunSpec,
         record: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"sample": index, **point,
                           "status": record.get("status"), "failure": record.get("failure"),
                           "bounded": bool(record.get("bounded")), "diverged": diverged(record),
                           "max_tracking_error": nan_if_none(record.get("max_tracking_error"))}
    row.update(metric_columns(record, EXTRA_MEASURES))
    row["wall_time"] = nan_if_none(record.get("wall_time"))
    row["message"] = record.get("message", "")
    row["key"] = spec.key
    return row


def run_sweep(config: SweepConfig, out: Path | None = None, executor=None,
              workers: int | None = None,
              progress: Callable[[float], None] | None = None,
              on_record: Callable[[RunSpec, RunRecord], None] | None = None) -> SweepResult:
    """Run (or resume, from ``out``/runs.jsonl) a sweep and summarise it."""
    start = wallclock.perf_counter()
    if out is not None and config.out is None:
        config = replace(config, out=Path(out))
    plan = plan_sweep(config)
    _, batch = execute_stored(plan.specs, out, "sweep", executor, workers, progress,
                              keep_signals=False, on_record=on_record)
    rows = [_row(index, point, spec, batch.records[spec.key])
            for index, (point, spec) in enumerate(zip(plan.points, plan.specs))]
    summary = {name: _statistics([r[name] for r in rows])
               for name in ["max_tracking_error", *METRIC_UNITS, *EXTRA_MEASURES, "wall_time"]}
    good = [r for r in rows if r["status"] == "ok"]
    settled = [r for r in good if math.isfinite(r["settling_time"])]
    counts = {"runs": len(rows), "bounded": len(good),
              "diverged": sum(r["diverged"] for r in rows),
              "failed": sum(r["status"] != "ok" and not r["diverged"] for r in rows)}
    return SweepResult(plan.described, rows, summary,
                       converged_share=len(good) / len(rows) if rows else math.nan,
                       settled_share=len(settled) / len(rows) if rows else math.nan,
                       executed=batch.executed, reused=batch.reused,
                       wall_time=wallclock.perf_counter() - start, counts=counts)


def write_results(result: SweepResult, out: Path) -> list[Path]:
    """results.csv (one row per run), summary.csv (statistics) and results.json."""
    out = Path(out)
    paths = [write_table(result.runs, out / "results.csv")]
    paths.append(write_table([{"measure": name, **stats} for name, stats in
                              result.summary.items()], out / "summary.csv"))
    paths.append(write_json(result.to_json(), out / "results.json"))
    return paths


def _values(row: dict[str, Any], varied: list[str]) -> str:
    return ", ".join(f"{name} = {row[name]:.6g}" if isinstance(row[name], float)
                     else f"{name} = {row[name]}" for name in varied)


def summary_lines(result: SweepResult, failures_shown: int = 5) -> list[str]:
    """A few lines for the terminal: counts, the RMS error over all runs, the failures."""
    rms = result.summary["rms_error"]
    counts = result.counts
    lines = [f"{counts['runs']} runs: {counts['bounded']} bounded, {counts['diverged']} diverged, "
             f"{counts['failed']} failed otherwise; "
             f"{100 * result.settled_share:.0f} % settled into the band",
             f"RMS tracking error over all {rms['n']} runs that have one: mean {rms['mean']:.4g} "
             f"rad, median {rms['median']:.4g}, p95 {rms['p95']:.4g}, max {rms['max']:.4g}"]
    failed = [row for row in result.runs if row["status"] != "ok"]
    for row in failed[:failures_shown]:
        lines.append(f"sample {row['sample']} ({_values(row, result.varied)}) failed: "
                     f"{row['message']}")
    if len(failed) > failures_shown:
        lines.append(f"... and {len(failed) - failures_shown} more failures (results.csv has "
                     "every message)")
    lines.append(f"{result.executed} runs executed, {result.reused} reused from runs.jsonl")
    return lines
