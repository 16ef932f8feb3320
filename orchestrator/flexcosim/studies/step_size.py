"""Step-size studies: accuracy, stability and control quality against the macro step.

A study runs a grid of co-simulations of one SSP system, (coupling algorithm) x (macro step H)
x (controller step C, optional), plus one fine-step reference per controller step (Gauss-Seidel
at ``reference_step``, by default the smallest H / 10), on the run machinery of
flexcosim.runs.batch (stored, resumable, in worker processes). For every run it reports:

- the error against the reference of the plant's ``theta``, ``dtheta`` and ``tip_deflection``
  (max and RMS) on a time grid common to every run: the least common multiple of the runs'
  sample spacings where that leaves at least ``MIN_GRID_POINTS`` points (exact samples, no
  interpolation error in the measured order), else ``error_grid`` with linear interpolation;
- the control measures of flexcosim.analysis.metrics after the transient window (default a quarter
  of the stop time), the wall time, and whether the run stayed bounded (flexcosim.runs:
  every FMU call returned fmi2OK, every value finite, and max |theta - r| after the transient
  below ``bound``).

Per (algorithm, controller step) it derives the **observed order of convergence** (least-squares
slope of log10(error) against log10(H) over the asymptotic range of the bounded runs, beside
the order theory expects, or the series labelled pre-asymptotic with the trend of its local
orders: flexcosim.studies.verification) and the **stability boundary** (the largest H with
every smaller step bounded, and the smallest H that is not). The
definitions and their reasons are in docs/cosimulation.md. Studies return data
(:class:`StudyResult`); :func:`write_results` writes results.csv and results.json;
flexcosim.figures.plots.study_figures draws the figures; the CLI is a thin layer.
"""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.analysis.metrics import METRIC_UNITS, time_grid
from flexcosim.analysis.orders import ORDER_TOLERANCE, expected_order
from flexcosim.master.execution import ALGORITHMS
from flexcosim.master.extrapolation import check_order
from flexcosim.runs.batch import execute_stored
from flexcosim.runs.checks import (
    Limits,
    check_input_derivatives,
    check_output_folder,
    check_overrides,
    check_positive,
    read_archive,
    run_window,
    step_multiple,
)
from flexcosim.runs.replacements import checked_replacements
from flexcosim.runs.run import STORE_DT, RunRecord, RunSpec
from flexcosim.runs.setup import STORED_PLANT_SIGNALS, Roles, SetupError
from flexcosim.runs.store import RunStore, content_digest, jsonable, metric_columns, nan_if_none
from flexcosim.runs.tables import write_json, write_table
from flexcosim.studies.axis_checks import check_settings_rules, model_declarations
from flexcosim.studies.verification import verify
from flexcosim.system.model import ParameterValue, System
from flexcosim.system.ssp import fmu_variables

#: The plant signals compared with the reference: short name used in results.
ERROR_SIGNALS = STORED_PLANT_SIGNALS

ERROR_UNITS = {"theta": "rad", "dtheta": "rad/s", "tip_deflection": "m"}

#: The least-common-multiple grid is used only if it leaves at least this many points.
MIN_GRID_POINTS = 50


DEFINITIONS = {
    "bounded": "the run reaches the stop time with no FMU error and finite values, and "
               "max |plant.theta - reference.r| over t >= transient <= bound",
    "error": "max and RMS over the run of (signal - reference signal) on the study's "
             "common grid t0 + k error_grid (the least common multiple of the runs' sample "
             "spacings: exact samples, or a given/1 ms grid with linear interpolation); the "
             "reference is Gauss-Seidel at the reference step with the same controller step",
    "order": "least-squares slope of log(error) against log(step) over the asymptotic range "
             "of one series (algorithm, extrapolation K, controller step), bounded runs with "
             "error > 0; over every such step when there is no asymptotic range "
             "(asymptotic false, label pre-asymptotic); order_all_steps is always the fit "
             "over every step",
    "local_orders": "ln(e[i+1] / e[i]) / ln(h[i+1] / h[i]) between consecutive steps",
    "asymptotic_range": "[h_min, h_max] of the longest run of consecutive local orders from "
                        "the smallest step up (at least two: three steps), all positive, "
                        "their spread (max - min) at most tolerance times the expected order "
                        "(their mean where theory gives none) and each within tolerance times "
                        "the expected order of it; null if none",
    "expected_order": "the order theory gives the series (docs/cosimulation.md#input-"
                      "extrapolation): 1 for the sampled controller reading; else 1 held, 2 "
                      "with input derivatives or extrapolation K >= 1 (a held mean caps K = 2 "
                      "at 2)",
    "tolerance": f"the stated tolerance of the range, relative ({ORDER_TOLERANCE:g})",
    "label": "asymptotic (an asymptotic range) or pre-asymptotic",
    "trend": "what the local orders do as the step grows, over the range or, without one, "
             "over every step: steady (they hold an order, or agree with each other away "
             "from the expected one), rising, falling (monotone) or scattered",
    "order_uncertainty": "largest |local order - order| over the asymptotic range",
    "gci": "Roache's grid convergence index of each pair of consecutive steps, on the finer "
           "step: safety_factor |e_coarse - e_fine| / (r^order - 1); in the asymptotic range "
           "safety factor 1.25 with the range's order, outside it 3 with the expected order "
           "(else the fit over every step)",
    "richardson_order": "reference-free order from the differences of consecutive solutions "
                        "d_i = C h_i^p (r_i^p - 1), over the range's steps",
    "richardson_fine_order": "the same from the three smallest steps of the range (Roache's "
                             "three-grid order), the p of Richardson's estimate",
    "richardson_errors": "per step, the distance of each run to Richardson's step-zero estimate "
                         "f_0 = f_1 + (f_1 - f_2) / (r^p - 1) from the two smallest steps of the "
                         "range, p = richardson_fine_order (reference-free); nan outside the "
                         "range",
    "stability boundary": "largest_bounded_step: largest H with every run at a step <= H "
                          "bounded; smallest_unbounded_step: smallest H whose run is not",
}


# -- the study -------------------------------------------------------------------------------
@dataclass
class StudyConfig:
    """A step-size study: the grid and the analysis settings (see the module doc).

    ``plant``, ``controller``, ``reference``: the components playing these roles (default:
    runs.Roles.for_system). ``limits``: the most runs and macro steps the study may have.
    """

    ssp: Path
    steps: list[float]
    algorithms: list[str] = field(default_factory=lambda: list(ALGORITHMS))
    extrapolation: list[int] = field(default_factory=lambda: [0])
    input_derivatives: bool = False
    controller_steps: list[float] | None = None
    controller: str | None = None
    stop_time: float | None = None
    reference_step: float | None = None
    reference_algorithm: str = "gauss-seidel"
    transient: float | None = None
    bound: float = 1.0
    error_grid: float | None = None
    analysis_dt: float = 1e-3
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    plant: str | None = None
    reference: str | None = None
    limits: Limits = field(default_factory=Limits)
    out: Path | None = None
    #: components replaced by FMU paths or in-process objects (flexcosim.runs.replacements)
    replace: dict[str, Any] = field(default_factory=dict)


@dataclass
class StudyPlan:
    """The runs of a study: (group, spec) of the grid in grid order, and one reference per
    group. A group is the controller step C of --controller-steps, or None when the
    controller keeps the system's own step multiple (it then follows the macro step)."""

    config: StudyConfig
    start_time: float
    stop_time: float
    transient: float
    reference_step: float
    grid: list[tuple[float | None, RunSpec]]
    references: dict[float | None, RunSpec]
    #: whether the controller is read as the sampled (digital) controller: the theory of the
    #: series' orders (flexcosim.analysis.orders.expected_order)
    sampled: bool = False

    def expected_order(self, extrapolation: int, controller_step: float | None = None
                       ) -> float | None:
        """The order theory gives the series with extrapolation order K; None with a fixed
        controller step (refining H then refines the plant's own integration only)."""
        if controller_step is not None:
            return None
        return expected_order(extrapolation, self.sampled, self.config.input_derivatives)


def _checked_steps(config: StudyConfig) -> list[float]:
    if not config.steps:
        raise SetupError("no steps: give --steps H1 H2 ...")
    for h in config.steps:
        check_positive(h, "--steps")
    for h in config.controller_steps or []:
        check_positive(h, "--controller-steps")
    check_positive(config.reference_step, "--reference-step")
    check_positive(config.error_grid, "--error-grid")
    check_positive(config.analysis_dt, "the analysis grid step")
    for algorithm in [*config.algorithms, config.reference_algorithm]:
        if algorithm not in ALGORITHMS:
            raise SetupError(f"--algorithms {algorithm}: unknown, choose {' or '.join(ALGORITHMS)}")
    config.limits.check_runs(len(config.algorithms) * len(config.steps)
                             * len(config.controller_steps or [None]), "the study")
    return sorted({float(h) for h in config.steps})


def _checked_reference_step(config: StudyConfig, steps: list[float]) -> float:
    reference_step = config.reference_step if config.reference_step is not None \
        else steps[0] / 10.0
    if reference_step > steps[0] * (1 + 1e-12):
        raise SetupError(f"--reference-step {reference_step:g}: must not be coarser than the "
                         f"smallest studied step {steps[0]:g} s")
    return float(reference_step)


def plan_study(config: StudyConfig) -> StudyPlan:
    """Check the configuration and lay out every run; raises SetupError (one line)."""
    steps = _checked_steps(config)
    check_output_folder(config.out)
    system = read_archive(config.ssp)
    replacements = checked_replacements(system, config.replace)
    if config.input_derivatives:
        check_input_derivatives(system, config.extrapolation)
    parameters = check_overrides(system, config.parameters, "--set")
    check_settings_rules(system, parameters)
    roles = Roles.for_system(system, plant=config.plant, controller=config.controller,
                             reference=config.reference)
    stop_time, transient = run_window(system, config.stop_time, config.transient, config.bound)
    if steps[-1] > stop_time - system.start_time:
        raise SetupError(f"--steps {steps[-1]:g}: longer than the run ({stop_time:g} s)")
    reference_step = _checked_reference_step(config, steps)
    orders = sorted({check_order(k) for k in config.extrapolation})
    if not orders:
        raise SetupError("--extrapolation: give at least one order")
    controller_steps = None
    if config.controller_steps is not None:
        controller_steps = sorted({float(c) for c in config.controller_steps})
        if controller_steps[-1] > stop_time - system.start_time:
            raise SetupError(f"--controller-steps {controller_steps[-1]:g}: longer than the run "
                             f"({stop_time - system.start_time:g} s); the controller would "
                             "never sample")
    path = Path(config.ssp)
    base = RunSpec(ssp=str(path.resolve()), ssp_digest=content_digest(path, exclude=config.out),
                   algorithm="gauss-seidel", step=steps[0], stop_time=stop_time,
                   transient=transient, bound=float(config.bound),
                   analysis_dt=float(config.analysis_dt), roles=roles,
                   parameters=tuple(sorted(parameters.items())),
                   input_derivatives=bool(config.input_derivatives), replacements=replacements)
    grid: list[tuple[float | None, RunSpec]] = []
    references: dict[float | None, RunSpec] = {}
    groups: list[float | None] = controller_steps if controller_steps is not None else [None]
    for group in groups:
        what = f"--controller-steps {group:g}" if group is not None else ""
        ref_multiple = None if group is None else step_multiple(group, reference_step,
                                                                f"{what} (reference step)")
        references[group] = replace(base, algorithm=config.reference_algorithm,
                                    step=reference_step, controller_multiple=ref_multiple,
                                    extrapolation=orders[-1])
        for algorithm in config.algorithms:
            for order in orders:
                for h in steps:
                    multiple = None if group is None else step_multiple(group, h,
                                                                        f"{what} (macro step)")
                    grid.append((group, replace(base, algorithm=algorithm, step=h,
                                                controller_multiple=multiple,
                                                extrapolation=order)))
    _check_single_rate_options([*(spec for _, spec in grid), *references.values()])
    config.limits.check_steps([*references.values(), *(spec for _, spec in grid)])
    return StudyPlan(config, float(system.start_time), stop_time, transient, reference_step,
                     grid, references, controller_sampled(system, roles.controller))


def controller_sampled(system: System, controller: str) -> bool:
    """Whether ``controller`` is read as a sampled (digital) controller: its parameter
    ``reading`` (as set, else its start value in the FMU) is the item "sampled" of the
    model's declaration (docs/cosimulation.md#controller-reading); False for an FMU without
    it (a model of continuous time, as the analytic test FMUs)."""
    component = system.components[controller]
    if "reading" not in fmu_variables(component.fmu):
        return False
    from fmpy import read_model_description  # deferred: only for a controller with readings

    description = read_model_description(str(component.fmu))
    parameters, _ = model_declarations(description.modelName)
    items = next((p.items for p in parameters if p.name == "reading"), None)
    value = component.parameters.get("reading")
    if value is None:
        value = next(v.start for v in description.modelVariables if v.name == "reading")
    if not items or not 1 <= int(value) <= len(items):
        return False
    return items[int(value) - 1][0] == "sampled"


def _check_single_rate_options(specs: list[RunSpec]) -> None:
    """--extrapolation K > 0 and --input-derivatives need every component to step every macro
    step (flexcosim.master.execution): a multi-rate run of --controller-steps with either
    would fail at set-up, so the study is refused before any runs."""
    for spec in specs:
        if spec.controller_multiple not in (None, 1) and (spec.extrapolation
                                                           or spec.input_derivatives):
            option = (f"--extrapolation {spec.extrapolation}" if spec.extrapolation
                      else "--input-derivatives")
            raise SetupError(f"{option} with --controller-steps "
                             f"{spec.controller_multiple * spec.step:g}: the controller would "
                             f"step every {spec.controller_multiple} macro steps of "
                             f"{spec.step:g} s, and {option.split()[0]} needs every component "
                             "to step every macro step")


def common_multiple(spacings: Iterable[float]) -> float:
    """The least common multiple of time spacings (as exact fractions of a nanosecond grid)."""
    from fractions import Fraction

    total = None
    for spacing in spacings:
        fraction = Fraction(spacing).limit_denominator(10 ** 9)
        if total is None:
            total = fraction
        else:
            total = Fraction(math.lcm(total.numerator * fraction.denominator,
                                      fraction.numerator * total.denominator),
                             total.denominator * fraction.denominator)
    if total is None:
        raise ValueError("no spacings")
    return float(total)


def error_grid(plan: StudyPlan) -> tuple[float, bool]:
    """(grid step, exact) of the study's common error grid (see the module doc)."""
    if plan.config.error_grid is not None:
        return float(plan.config.error_grid), False
    specs = [spec for _, spec in plan.grid] + list(plan.references.values())
    grid = common_multiple(spec.sample_spacing for spec in specs)
    if (plan.stop_time - plan.start_time) / grid + 1 >= MIN_GRID_POINTS:
        return grid, True
    return STORE_DT, False


def compare(signals: dict[str, np.ndarray] | None, reference: dict[str, np.ndarray] | None,
            grid_step: float, t0: float = 0.0, plant: str = "plant") -> dict[str, float]:
    """Max and RMS of (signal - reference) for each error signal, on t0 + k grid_step up to
    where both signals reach (values at the grid times by linear interpolation, which returns
    the samples themselves where the grid meets them)."""
    out = {}
    for name in ERROR_SIGNALS:
        out[f"error_{name}_max"] = math.nan
        out[f"error_{name}_rms"] = math.nan
    if not signals or not reference or "time" not in signals or "time" not in reference:
        return out
    if len(signals["time"]) == 0 or len(reference["time"]) == 0:
        return out
    t_end = min(float(signals["time"][-1]), float(reference["time"][-1]))
    grid = time_grid(t0, t_end, grid_step)
    for name in ERROR_SIGNALS:
        column = f"{plant}.{name}"
        difference = (np.interp(grid, signals["time"], signals[column])
                      - np.interp(grid, reference["time"], reference[column]))
        with np.errstate(all="ignore"):
            out[f"error_{name}_max"] = float(np.max(np.abs(difference)))
            out[f"error_{name}_rms"] = float(np.sqrt(np.mean(difference ** 2)))
    return out


def fit_order(steps: list[float], errors: list[float]) -> tuple[float, float, int]:
    """(slope, intercept, points) of log10(error) = slope log10(step) + intercept.

    Points with a non-finite or non-positive error are left out; nan with fewer than two.
    """
    pairs = [(h, e) for h, e in zip(steps, errors) if e is not None and math.isfinite(e) and e > 0]
    if len(pairs) < 2 or len({h for h, _ in pairs}) < 2:
        return math.nan, math.nan, len(pairs)
    x = np.log10([h for h, _ in pairs])
    y = np.log10([e for _, e in pairs])
    slope, intercept = np.polyfit(x, y, 1)
    return float(slope), float(intercept), len(pairs)


def stability_boundary(steps: list[float], bounded: list[bool]) -> dict[str, Any]:
    """Largest step with every smaller step bounded, and the smallest unbounded step."""
    pairs = sorted(zip(steps, bounded))
    largest = None
    smallest_unbounded = None
    for h, ok in pairs:
        if not ok:
            smallest_unbounded = h
            break
        largest = h
    monotone = smallest_unbounded is None or not any(ok for h, ok in pairs
                                                     if h > smallest_unbounded)
    return {"largest_bounded_step": largest, "smallest_unbounded_step": smallest_unbounded,
            "monotone": monotone}


#: Columns of results.csv, in order (metrics follow the error columns).
RUN_COLUMNS = ["algorithm", "extrapolation", "step", "controller_step", "status", "failure", "bounded",
               "max_tracking_error"] + [f"error_{n}_{m}" for n in ERROR_SIGNALS
                                         for m in ("max", "rms")]


@dataclass
class StudyResult:
    """The rows of a study and what was derived from them (all JSON-serialisable).

    ``runs``: one dict per grid run (RUN_COLUMNS, the metrics, wall_time, message, key).
    ``references``: the reference runs (one per controller step). ``orders``: one dict per
    (algorithm, controller_step, signal, measure) with the fitted ``order``. ``boundaries``:
    one dict per (algorithm, controller_step).
    """

    config: dict[str, Any]
    runs: list[dict[str, Any]]
    references: list[dict[str, Any]]
    orders: list[dict[str, Any]]
    boundaries: list[dict[str, Any]]
    executed: int = 0
    reused: int = 0
    wall_time: float = 0.0

    def order(self, algorithm: str, signal: str = "theta", measure: str = "rms",
              controller_step: float | None = None) -> float:
        """The fitted order of one series (an algorithm, or series_name(algorithm, K)) and
        controller step."""
        for row in self.orders:
            if (row["series"], row["signal"], row["measure"]) == (algorithm, signal, measure) \
                    and _same(row["controller_step"], controller_step):
                return row["order"]
        raise KeyError(f"no order for {algorithm}, {signal} {measure}, controller step "
                       f"{controller_step}")

    def verification(self, series: str, controller_step: float | None = None,
                     signal: str = "theta", measure: str = "rms") -> dict[str, Any]:
        """The whole order row (verification fields included) of one series."""
        for row in self.orders:
            if (row["series"], row["signal"], row["measure"]) == (series, signal, measure) \
                    and _same(row["controller_step"], controller_step):
                return row
        raise KeyError(f"no order for {series}, {signal} {measure}, controller step "
                       f"{controller_step}")

    def boundary(self, algorithm: str, controller_step: float | None = None) -> dict[str, Any]:
        """The stability boundary of one algorithm (and controller step)."""
        for row in self.boundaries:
            if row["series"] == algorithm and _same(row["controller_step"], controller_step):
                return row
        raise KeyError(f"no boundary for {algorithm}, controller step {controller_step}")

    def groups(self) -> list[tuple[str, float | None]]:
        """(series, controller step group) pairs in grid order (series_name)."""
        seen: list[tuple[str, float | None]] = []
        for row in self.runs:
            pair = (row["series"], row["group"])
            if pair not in seen:
                seen.append(pair)
        return seen

    def to_json(self) -> dict[str, Any]:
        return jsonable({"config": self.config, "definitions": DEFINITIONS,
                          "runs": self.runs, "references": self.references,
                          "orders": self.orders, "boundaries": self.boundaries,
                          "verification": [row for row in self.orders if row["signal"] == "theta"
                                           and row["measure"] == "rms"],
                          "executed": self.executed, "reused": self.reused,
                          "wall_time": self.wall_time})


def _same(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def series_name(algorithm: str, extrapolation: int) -> str:
    """The name of one series of a study: the algorithm, with its extrapolation order K > 0."""
    return algorithm if not extrapolation else f"{algorithm}, K={extrapolation}"


def _row(spec: RunSpec, record: dict[str, Any], group: float | None) -> dict[str, Any]:
    row = {"algorithm": spec.algorithm, "extrapolation": spec.extrapolation,
           "series": series_name(spec.algorithm, spec.extrapolation), "step": spec.step,
           "controller_step": record.get("controller_step"), "group": group,
           "status": record.get("status"), "failure": record.get("failure"),
           "bounded": bool(record.get("bounded")),
           "max_tracking_error": nan_if_none(record.get("max_tracking_error")),
           "wall_time": nan_if_none(record.get("wall_time")),
           "message": record.get("message", ""), "key": spec.key}
    row.update(metric_columns(record))
    return row


def run_study(config: StudyConfig, out: Path | None = None, executor=None,
              workers: int | None = None,
              progress: Callable[[float], None] | None = None,
              on_record: Callable[[RunSpec, RunRecord], None] | None = None) -> StudyResult:
    """Run (or resume, from ``out``/runs.jsonl) a step-size study and analyse it."""
    start = wallclock.perf_counter()
    if out is not None and config.out is None:
        config = replace(config, out=Path(out))
    plan = plan_study(config)
    specs = list(plan.references.values()) + [spec for _, spec in plan.grid]
    store, batch = execute_stored(specs, out, "study", executor, workers, progress,
                                  on_record=on_record)
    references, reference_signals = _reference_rows(plan, batch.records, store)
    grid_step, exact = error_grid(plan)
    solutions: dict[str, dict[str, np.ndarray]] = {}
    rows = _grid_rows(plan, batch.records, store, reference_signals, grid_step, solutions)
    orders, boundaries = _orders_and_boundaries(rows, solutions, plan.expected_order)
    return StudyResult(_summary(config, plan, grid_step, exact), rows, references, orders,
                       boundaries, batch.executed, batch.reused, wallclock.perf_counter() - start)


def _reference_rows(plan: StudyPlan, records: dict[str, dict[str, Any]],
                    store: RunStore) -> tuple[list[dict[str, Any]], dict[float | None, Any]]:
    """The reference runs' rows, and each group's reference signals (None if it failed)."""
    references = []
    signals = {}
    for group, spec in plan.references.items():
        record = records[spec.key]
        signals[group] = store.signals(spec.key) if record.get("status") == "ok" else None
        references.append(_row(spec, record, group))
    return references, signals


def on_grid(signals: dict[str, np.ndarray], grid: np.ndarray, plant: str) -> dict[str, np.ndarray]:
    """The error signals of a run at the times ``grid`` (linear interpolation, which returns
    the samples themselves where the grid meets them)."""
    return {name: np.interp(grid, signals["time"], signals[f"{plant}.{name}"])
            for name in ERROR_SIGNALS}


def _grid_rows(plan: StudyPlan, records: dict[str, dict[str, Any]], store: RunStore,
               reference_signals: dict[float | None, Any], grid_step: float,
               solutions: dict[str, dict[str, np.ndarray]]) -> list[dict[str, Any]]:
    """One row per grid run, with its errors against its group's reference, in column order:
    RUN_COLUMNS, the metrics, the rest. ``solutions`` gets, per key of a bounded run, its
    error signals on the common grid (for the reference-free Richardson estimate)."""
    rows = []
    grid = time_grid(plan.start_time, plan.stop_time, grid_step)
    for group, spec in plan.grid:
        record = records[spec.key]
        row = _row(spec, record, group)
        signals = store.signals(spec.key) if record.get("completed") else None
        if signals is not None and record.get("status") == "ok":
            solutions[spec.key] = on_grid(signals, grid, spec.roles.plant)
        row.update(compare(signals, reference_signals[group], grid_step, plan.start_time,
                           spec.roles.plant))
        ordered = {c: row[c] for c in RUN_COLUMNS}
        ordered.update({c: row[c] for c in METRIC_UNITS})
        ordered.update({c: v for c, v in row.items() if c not in ordered})
        rows.append(ordered)
    return rows


def _orders_and_boundaries(rows: list[dict[str, Any]],
                           solutions: dict[str, dict[str, np.ndarray]] | None = None,
                           expected: Callable[[int, float | None], float | None] | None = None
                           ) -> tuple[list[dict], list[dict]]:
    """Per (series, group), in the order of the rows: the verified orders of every error
    signal and measure (bounded runs only; flexcosim.studies.verification; ``expected``: the
    order theory gives an extrapolation order K and group, StudyPlan.expected_order), and the
    stability boundary. Each row gets its Richardson error estimates."""
    solutions = solutions or {}
    expected = expected or (lambda extrapolation, group: None)
    orders = []
    boundaries = []
    pairs = []
    for row in rows:
        if (row["series"], row["group"]) not in pairs:
            pairs.append((row["series"], row["group"]))
    for series, group in pairs:
        members = [r for r in rows if r["series"] == series and _same(r["group"], group)]
        good = [r for r in members if r["status"] == "ok"]
        which = {"algorithm": members[0]["algorithm"],
                 "extrapolation": members[0]["extrapolation"], "series": series,
                 "controller_step": group}
        good.sort(key=lambda r: r["step"])
        for name in ERROR_SIGNALS:
            for measure in ("rms", "max"):
                column = f"error_{name}_{measure}"
                found = _fit(good, column, {r["step"]: solutions[r["key"]][name] for r in good
                                            if r["key"] in solutions}, measure,
                             expected(which["extrapolation"], group))
                orders.append({**which, "signal": name, "measure": measure, **found})
                estimated = dict(zip(found["steps"], found["richardson_errors"]))
                for row in members:
                    row[f"richardson_{column}"] = estimated.get(row["step"], math.nan)
        boundary = stability_boundary([r["step"] for r in members],
                                      [r["status"] == "ok" for r in members])
        boundaries.append({**which, **boundary})
    return orders, boundaries


def _fit(good: list[dict[str, Any]], column: str, solutions: dict[float, np.ndarray],
         measure: str, expected: float | None = None) -> dict[str, Any]:
    """The verified order of ``column`` against the step (over the asymptotic range if there
    is one, else over every step), the line drawn (intercept, step_min, step_max: the
    range's) and the fields of study_verification.verify."""
    found = verify([r["step"] for r in good], [r[column] for r in good], solutions, measure,
                   expected)
    low, high = found["asymptotic_range"] or (None, None)
    used = [(h, e) for h, e in zip(found["steps"], found["errors"])
            if low is None or low <= h <= high]
    _, intercept, n = fit_order([h for h, _ in used], [e for _, e in used])
    return {"order": found.pop("order"), "intercept": intercept, "points": n,
            "step_min": used[0][0] if used else None, "step_max": used[-1][0] if used else None,
            **found}


def _summary(config: StudyConfig, plan: StudyPlan, grid_step: float, exact: bool) -> dict[str, Any]:
    """The study's settings as run (results.json's "config")."""
    return {"ssp": str(config.ssp), "steps": sorted({float(h) for h in config.steps}),
            "algorithms": list(config.algorithms),
            "extrapolation": sorted(set(config.extrapolation)),
            "input_derivatives": bool(config.input_derivatives),
            "controller_steps": (sorted({float(c) for c in config.controller_steps})
                                 if config.controller_steps is not None else None),
            "controller": plan.references[next(iter(plan.references))].roles.controller,
            "stop_time": plan.stop_time,
            "reference_step": plan.reference_step,
            "reference_algorithm": config.reference_algorithm,
            "transient": plan.transient, "bound": config.bound,
            "error_grid": grid_step, "error_grid_exact": exact,
            "analysis_dt": config.analysis_dt,
            "parameters": dict(config.parameters)}


def write_results(result: StudyResult, out: Path) -> list[Path]:
    """results.csv (one row per grid run) and results.json (everything) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_table(result.runs, out / "results.csv")]
    paths.append(write_json(result.to_json(), out / "results.json"))
    return paths


TRENDS = {"rising": "rise with the step", "falling": "fall with the step",
          "scattered": "scatter", "steady": "agree with each other"}


def _order_text(row: dict[str, Any]) -> str:
    """The order of one series for the terminal: asymptotic over its range, beside the
    expected order, or pre-asymptotic with the trend of its local orders named."""
    local = ", ".join(f"{p:.2f}" for p in row["local_orders"])
    expected = row.get("expected_order")
    theory = "" if expected is None else f", expected {expected:g}"
    if len(row["local_orders"]) < 2:
        return (f"order {row['order']:.3f} (RMS theta error{theory}) pre-asymptotic: fewer "
                f"than three bounded steps with an error to compare")
    if not row["asymptotic"]:
        off = " but not with the expected order" if row["trend"] == "steady" else ""
        return (f"order {row['order']:.3f} (RMS theta error, fitted over every step{theory}) "
                f"pre-asymptotic: the local orders ({local}, from the smallest step up) "
                f"{TRENDS.get(row['trend'], 'differ')}{off}; GCI safety factor "
                f"{row['safety_factor']:g}")
    low, high = row["asymptotic_range"]
    free = row["richardson_order"]
    return (f"order {row['order']:.3f} +- {row['order_uncertainty']:.3f} (RMS theta error"
            f"{theory}) asymptotic over {low:g}-{high:g} s (local orders {local}; within "
            f"{row['tolerance']:.0%}; reference-free {free:.3f}; GCI safety factor "
            f"{row['safety_factor']:g})")


def summary_lines(result: StudyResult) -> list[str]:
    """A few lines for the terminal: orders, boundaries, failures, runs executed/reused."""
    lines = []
    for algorithm, group in result.groups():
        label = algorithm + ("" if group is None else f", controller step {group:g} s")
        order = _order_text(result.verification(algorithm, group))
        boundary = result.boundary(algorithm, group)
        stable, unstable = boundary["largest_bounded_step"], boundary["smallest_unbounded_step"]
        if unstable is not None:
            kind = next(r["failure"] for r in result.runs if r["series"] == algorithm
                        and _same(r["group"], group) and _same(r["step"], unstable))
            kind = "unbounded" if kind == "unbounded" else f"failed: {kind} error"
        if unstable is None:
            where = f"bounded at every step up to {stable:g} s"
        elif stable is None:
            where = f"not bounded already at {unstable:g} s ({kind})"
        else:
            where = f"bounded up to {stable:g} s, not at {unstable:g} s ({kind})"
        lines.append(f"{label}: {order}; {where}")
    failed = [r for r in result.runs if r["status"] != "ok"]
    for reference in result.references:
        if reference["status"] != "ok":
            lines.append(f"the reference run (h = {reference['step']:g} s) failed, so there are "
                         f"no errors: {reference['message']}")
    other = [r for r in failed if r["failure"] != "unbounded"]
    for row in other[:3]:
        lines.append(f"{row['algorithm']} at {row['step']:g} s failed: {row['message']}")
    if len(other) > 3:
        lines.append(f"... and {len(other) - 3} more failures (results.csv has every message)")
    lines.append(f"{len(result.runs)} grid runs ({len(failed)} failed); "
                 f"{result.executed} runs executed, {result.reused} reused from runs.jsonl")
    return lines
