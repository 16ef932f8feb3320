"""Parameter sweeps: Monte Carlo (or grid) robustness studies of one SSP system.

``flexcosim sweep SSP --vary plant.m_tip=0:0.1 --vary plant.EI=1.5:2.5 --samples 50 --seed 1``
runs the system once per sample of the varied parameters (what the controller does not know:
payload mass, stiffness, disturbance amplitude, saturation bounds) and measures every run as a
study does (orchestrator.study.execute_run): the control measures of design/controller.md
section 6, boundedness (a run converges when it is bounded in the study's sense: no FMU error,
finite values, and max |theta - r| after the transient window below ``bound``) and wall time.

Variations (``--vary component.variable=SPEC``):

- ``LOW:HIGH``: a range. Monte Carlo draws uniformly in [LOW, HIGH]; if both ends are written
  as integers (``plant.n_modes=1:3``) it draws integers in [LOW, HIGH] inclusive. A grid takes
  ``levels`` evenly spaced values (integers: the distinct rounded ones).
- ``V1,V2,...``: a discrete set. Monte Carlo draws one of them with equal probability; a grid
  takes them all.

Samples are drawn with ``numpy.random.default_rng(seed)``, one variation after the other for
each sample, so the same seed gives the same samples (and the same run keys, so a sweep is
resumable from its runs.jsonl exactly as a study is). Failed runs are recorded with their
message; the summary statistics are over the runs that converged.
"""

from __future__ import annotations

import itertools
import json
import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.metrics import METRIC_UNITS
from orchestrator.study import (
    ALGORITHMS,
    RunSpec,
    RunStore,
    StudyError,
    content_digest,
    execute,
    jsonable,
    nan_if_none,
    step_multiple_of,
    write_table,
)
from orchestrator.system import ParameterValue, parse_value


@dataclass(frozen=True)
class Variation:
    """One varied parameter: a range [low, high] or a set of values."""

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
            return int(rng.integers(int(self.low), int(self.high) + 1))
        return float(rng.uniform(self.low, self.high))

    def levels(self, count: int) -> list[ParameterValue]:
        """The grid values: all of a set, or ``count`` evenly spaced over a range."""
        if self.values is not None:
            return list(self.values)
        assert self.low is not None and self.high is not None
        points = np.linspace(self.low, self.high, count) if count > 1 else np.array([self.low])
        if self.integer:
            return sorted({round(float(p)) for p in points})
        return [float(p) for p in points]


def parse_variation(text: str) -> Variation:
    """``component.variable=LOW:HIGH`` or ``component.variable=V1,V2,...``."""
    reference, sep, spec = text.partition("=")
    reference, spec = reference.strip(), spec.strip()
    if not sep or "." not in reference or not spec:
        raise StudyError(f"--vary {text}: expected component.variable=LOW:HIGH or "
                         "component.variable=V1,V2,...")
    if ":" in spec:
        low_text, _, high_text = spec.partition(":")
        try:
            low, high = float(low_text), float(high_text)
        except ValueError:
            raise StudyError(f"--vary {text}: LOW and HIGH must be numbers") from None
        if not (math.isfinite(low) and math.isfinite(high)) or high < low:
            raise StudyError(f"--vary {text}: need finite LOW <= HIGH")
        integer = all(part.strip().lstrip("+-").isdigit() for part in (low_text, high_text))
        return Variation(reference, low, high, None, integer)
    values = tuple(parse_value(v.strip()) for v in spec.split(",") if v.strip())
    if not values:
        raise StudyError(f"--vary {text}: no values")
    return Variation(reference, values=values)


@dataclass
class SweepConfig:
    """A sweep: the varied parameters, the sampling (``samples`` or ``levels``), the run."""

    ssp: Path
    variations: list[Variation]
    samples: int | None = None
    seed: int = 0
    levels: int | None = None
    algorithm: str = "gauss-seidel"
    step: float | None = None
    stop_time: float | None = None
    controller: str = "controller"
    controller_step: float | None = None
    transient: float | None = None
    bound: float = 1.0
    analysis_dt: float = 1e-3
    parameters: dict[str, ParameterValue] = field(default_factory=dict)


def sample_points(config: SweepConfig) -> list[dict[str, ParameterValue]]:
    """The parameter values of every run, in run order (reproducible from the seed)."""
    if not config.variations:
        raise StudyError("nothing to vary: give --vary component.variable=LOW:HIGH")
    names = [v.reference for v in config.variations]
    if len(set(names)) != len(names):
        raise StudyError("a parameter is varied twice")
    if (config.samples is None) == (config.levels is None):
        raise StudyError("give either --samples N (Monte Carlo) or --grid K (levels per range)")
    if config.samples is not None:
        if config.samples < 1:
            raise StudyError("--samples must be at least 1")
        rng = np.random.default_rng(config.seed)
        return [{v.reference: v.draw(rng) for v in config.variations}
                for _ in range(config.samples)]
    if config.levels < 1:
        raise StudyError("--grid must be at least 1")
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
    """Per-run rows, summary statistics over the converged runs, and the shares."""

    config: dict[str, Any]
    runs: list[dict[str, Any]]
    summary: dict[str, dict[str, float]]
    converged_share: float
    settled_share: float
    executed: int = 0
    reused: int = 0
    wall_time: float = 0.0

    @property
    def varied(self) -> list[str]:
        return [v["reference"] for v in self.config["variations"]]

    def to_json(self) -> dict[str, Any]:
        return jsonable({"config": self.config, "runs": self.runs, "summary": self.summary,
                          "converged_share": self.converged_share,
                          "settled_share": self.settled_share, "executed": self.executed,
                          "reused": self.reused, "wall_time": self.wall_time})


def run_sweep(config: SweepConfig, out: Path | None = None, executor=None,
              workers: int | None = None,
              progress: Callable[[float], None] | None = None) -> SweepResult:
    """Run (or resume, from ``out``/runs.jsonl) a sweep and summarise it."""
    from orchestrator.ssp import read_system

    start = wallclock.perf_counter()
    path = Path(config.ssp)
    if not path.exists():
        raise StudyError(f"{path}: no such file or folder")
    if config.algorithm not in ALGORITHMS:
        raise StudyError(f"unknown algorithm '{config.algorithm}'")
    points = sample_points(config)
    system = read_system(path)
    for reference in [*config.parameters, *(v.reference for v in config.variations)]:
        component = reference.partition(".")[0]
        if component not in system.components:
            raise StudyError(f"{reference}: the system has no component '{component}'")
    step = config.step if config.step is not None else system.step_size
    stop_time = config.stop_time if config.stop_time is not None else system.stop_time
    if step is None or not step > 0:
        raise StudyError("no step: give --step or set it in the system")
    if stop_time is None or not stop_time > system.start_time:
        raise StudyError("no stop time: give --stop-time or set the DefaultExperiment")
    transient = config.transient if config.transient is not None else 0.25 * (
        stop_time - system.start_time)
    multiple = None
    if config.controller_step is not None:
        if config.controller not in system.components:
            raise StudyError(f"--controller-step: no component '{config.controller}'")
        multiple = step_multiple_of(config.controller_step, step, "macro step")
    digest = content_digest(path)
    specs = []
    for point in points:
        parameters = dict(config.parameters)
        parameters.update(point)
        specs.append(RunSpec(ssp=str(path.resolve()), ssp_digest=digest,
                             algorithm=config.algorithm, step=float(step),
                             stop_time=float(stop_time), transient=float(transient),
                             bound=float(config.bound), analysis_dt=float(config.analysis_dt),
                             controller=config.controller, controller_multiple=multiple,
                             parameters=tuple(sorted(parameters.items()))))
    store = RunStore(out)
    batch = execute(specs, store, executor=executor, workers=workers, progress=progress,
                    keep_signals=False)
    rows = []
    for index, (point, spec) in enumerate(zip(points, specs)):
        record = batch.records[spec.key]
        row: dict[str, Any] = {"sample": index, **point,
                               "status": record.get("status"), "failure": record.get("failure"),
                               "bounded": bool(record.get("bounded")),
                               "max_tracking_error": nan_if_none(record.get("max_tracking_error"))}
        for name in METRIC_UNITS:
            row[name] = nan_if_none((record.get("metrics") or {}).get(name))
        row["wall_time"] = nan_if_none(record.get("wall_time"))
        row["message"] = record.get("message", "")
        row["key"] = spec.key
        rows.append(row)
    good = [r for r in rows if r["status"] == "ok"]
    summary = {name: _statistics([r[name] for r in good])
               for name in ["max_tracking_error", *METRIC_UNITS, "wall_time"]}
    settled = [r for r in good if math.isfinite(r["settling_time"])]
    described = {
        "ssp": str(config.ssp), "variations": [
            {"reference": v.reference, "low": v.low, "high": v.high,
             "values": list(v.values) if v.values is not None else None, "integer": v.integer}
            for v in config.variations],
        "samples": config.samples, "seed": config.seed, "levels": config.levels,
        "algorithm": config.algorithm, "step": float(step), "stop_time": float(stop_time),
        "controller_step": config.controller_step, "transient": float(transient),
        "bound": config.bound, "analysis_dt": config.analysis_dt, "parameters": dict(config.parameters)}
    return SweepResult(described, rows, summary,
                       converged_share=len(good) / len(rows) if rows else math.nan,
                       settled_share=len(settled) / len(rows) if rows else math.nan,
                       executed=batch.executed, reused=batch.reused,
                       wall_time=wallclock.perf_counter() - start)


def write_results(result: SweepResult, out: Path) -> list[Path]:
    """results.csv (one row per run), summary.csv (statistics) and results.json."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_table(result.runs, out / "results.csv")]
    paths.append(write_table([{"measure": name, **stats} for name, stats in
                              result.summary.items()], out / "summary.csv"))
    json_path = out / "results.json"
    json_path.write_text(json.dumps(result.to_json(), indent=1) + "\n", encoding="utf-8")
    paths.append(json_path)
    return paths


def summary_lines(result: SweepResult) -> list[str]:
    """A few lines for the terminal."""
    rms = result.summary["rms_error"]
    lines = [f"{len(result.runs)} runs: {100 * result.converged_share:.0f} % converged "
             f"(bounded), {100 * result.settled_share:.0f} % settled into the band",
             f"RMS tracking error over the converged runs: mean {rms['mean']:.4g} rad, "
             f"median {rms['median']:.4g}, p95 {rms['p95']:.4g}, max {rms['max']:.4g}"]
    for row in result.runs:
        if row["status"] != "ok":
            values = ", ".join(f"{name} = {row[name]:.6g}" if isinstance(row[name], float)
                               else f"{name} = {row[name]}" for name in result.varied)
            lines.append(f"sample {row['sample']} ({values}) failed: {row['message']}")
    lines.append(f"{result.executed} runs executed, {result.reused} reused from runs.jsonl")
    return lines
