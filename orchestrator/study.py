"""Step-size studies: accuracy, stability and control quality against the macro step.

A study runs a grid of co-simulations of one SSP system, (coupling algorithm) x (macro step H)
x (controller step C, optional), plus one fine-step reference per controller step, each run in
a worker process (orchestrator.executor), and returns for every run:

- the error against the reference of the plant's ``theta``, ``dtheta`` and ``tip_deflection``:
  max and RMS of the difference over the whole run on a time grid common to every run of the
  study. The reference runs Gauss-Seidel (no coupling delay) at ``reference_step``, by default
  the smallest macro step / 10, with the same controller step when one is set. Each run keeps
  its signals at its own communication points, thinned to about one per ``STORE_DT`` (1 ms)
  when its step is shorter; the common grid is by default the least common multiple of those
  sample spacings (e.g. 10 ms for steps 0.1, 0.2, 0.5, 1, 2, 5, 10 ms), where every run has an
  exact sample, so no interpolation error enters the measured order. When the least common
  multiple leaves fewer than ``MIN_GRID_POINTS`` points in the run (steps like 3 ms and 7 ms),
  or when ``error_grid`` is given, the grid is t0 + k error_grid (default 1 ms) and the signals
  are linearly interpolated onto it (results.json says which grid was used);
- the control measures of design/controller.md section 6 (orchestrator.metrics, on their
  fixed ``analysis_dt`` grid, 1 ms), with the transient window ``transient`` (default a quarter
  of the stop time: 5 s of the paper's 20 s);
- the wall time of the run, and whether the loop stayed bounded (below).

From the grid it derives, per (algorithm, controller step):

- the **observed order of convergence**: the least-squares slope of log10(error) against
  log10(H) over the bounded runs (runs with zero error, i.e. the reference itself, left out);
- the **stability boundary**: the largest step H_s such that every run with H <= H_s is
  bounded, and the smallest step H_u that is not (the boundary lies in (H_s, H_u]). A run is
  **bounded** when (1) it reaches the stop time with every FMU call returning fmi2OK (or
  fmi2Warning) and every recorded value finite, and (2) after the transient window the tracking
  error stays below ``bound``: max |plant.theta - reference.r| over t >= transient <= bound
  (default 1 rad, the initial offset of the paper's Example 1). A run that is not bounded is
  recorded as failed, with its message; the study goes on.

Runs are stored as they finish (:class:`RunStore`): one JSON line per run in ``runs.jsonl``
of the output folder, keyed by a hash of the run's configuration (archive content hash,
algorithm, step, controller step, stop time, parameters, analysis settings), and the run's
sampled signals in ``runs/<key>.npz``. A restarted study reads the store and runs
only the runs it lacks; a run appears once even when two roles share it (a reference equal to
a grid run). Runs that failed because their worker died are run again on restart; runs that
failed deterministically (unbounded, FMU error) are not.

Studies return data (:class:`StudyResult`); :func:`write_results` writes results.csv and
results.json; orchestrator.plotting.study_figures draws the figures; the CLI is a thin layer.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import tempfile
import threading
import time as wallclock
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.metrics import METRIC_UNITS, control_metrics
from orchestrator.system import ParameterValue

#: Columns every run records (the names of the flexcosim systems, design/interfaces.md).
RECORDED = [
    "reference.r", "plant.theta", "plant.dtheta", "plant.tip_deflection", "plant.tau_applied",
    "plant.Omega", "controller.u", "controller.e", "controller.Omega_hat",
]

#: The plant signals compared with the reference: column -> short name used in results.
ERROR_SIGNALS = {"plant.theta": "theta", "plant.dtheta": "dtheta",
                 "plant.tip_deflection": "tip_deflection"}

ERROR_UNITS = {"theta": "rad", "dtheta": "rad/s", "tip_deflection": "m"}

ALGORITHMS = ("jacobi", "gauss-seidel")

#: Stored signals keep about one sample per STORE_DT (runs with longer steps keep every point).
STORE_DT = 1e-3

#: The least-common-multiple grid is used only if it leaves at least this many points.
MIN_GRID_POINTS = 50

#: Bump when the meaning of a stored run changes, so that old runs.jsonl lines are not reused.
STORE_VERSION = 1

DEFINITIONS = {
    "bounded": "the run reaches the stop time with no FMU error and finite values, and "
               "max |plant.theta - reference.r| over t >= transient <= bound",
    "error": "max and RMS over the run of (signal - reference signal) on the study's "
             "common grid t0 + k error_grid (the least common multiple of the runs' sample "
             "spacings: exact samples, or a given/1 ms grid with linear interpolation); the "
             "reference is Gauss-Seidel at the reference step with the same controller step",
    "order": "least-squares slope of log10(error) against log10(step) over the bounded runs "
             "of one (algorithm, controller step) with error > 0",
    "stability boundary": "largest_bounded_step: largest H with every run at a step <= H "
                          "bounded; smallest_unbounded_step: smallest H whose run is not",
}


class StudyError(ValueError):
    """A study that cannot be set up: the message is one line for the command line."""


# -- one run ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run; its :attr:`key` identifies it in the store.

    ``ssp`` is where the archive is read (not part of the key: ``ssp_digest``, the hash of its
    content, is). ``controller_multiple``: the controller component's step multiple (its
    sample time is ``controller_multiple * step``); None keeps the system's own.
    """

    ssp: str
    ssp_digest: str
    algorithm: str
    step: float
    stop_time: float
    transient: float
    bound: float
    analysis_dt: float = 1e-3
    controller: str = "controller"
    controller_multiple: int | None = None
    parameters: tuple[tuple[str, ParameterValue], ...] = ()

    def identity(self) -> dict[str, Any]:
        """The fields that make a run what it is (the key is their hash)."""
        fields = asdict(self)
        del fields["ssp"]
        fields["parameters"] = [list(p) for p in self.parameters]
        fields["version"] = STORE_VERSION
        return fields

    @property
    def key(self) -> str:
        text = json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]

    @property
    def sample_stride(self) -> int:
        """Every how many communication points the stored signals keep one."""
        return max(1, math.floor(STORE_DT / self.step * (1.0 + 1e-9)))

    @property
    def sample_spacing(self) -> float:
        """Time between two stored samples [s]."""
        return self.sample_stride * self.step

    @property
    def cost(self) -> float:
        """Estimated cost in macro steps (plus set-up), to order and weigh the runs."""
        return self.stop_time / self.step + 2000.0


_RUN_LOCK = threading.Lock()  # one run at a time per process (Dask workers with threads)


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return text if text else type(error).__name__


def _materialize(spec: RunSpec, archive: bytes | None) -> str:
    """The path to read the system from: the shipped archive's bytes, written once per
    worker machine (content-addressed), or the spec's own path."""
    if archive is None:
        return spec.ssp
    folder = Path(tempfile.gettempdir()) / "flexcosim-shipped"
    target = folder / f"{spec.ssp_digest}{Path(spec.ssp).suffix or '.ssp'}"
    if not target.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        handle, staging = tempfile.mkstemp(dir=folder, prefix=".ship-")
        with os.fdopen(handle, "wb") as stream:
            stream.write(archive)
        os.replace(staging, target)
    return str(target)


def analysis_grid(t0: float, t_end: float, dt: float) -> np.ndarray:
    """The common grid t0 + k dt up to t_end (inclusive within rounding)."""
    n = math.floor((t_end - t0) / dt * (1.0 + 1e-12) + 1e-9) + 1
    return t0 + dt * np.arange(max(n, 0))


def boundedness(data: np.ndarray, transient: float, bound: float) -> tuple[bool, float]:
    """(bounded, max |theta - r| after the transient) of recorded rows (see the module doc)."""
    if len(data) == 0:
        return False, math.nan
    t = data["time"]
    error = np.abs(data["plant.theta"] - data["reference.r"])
    after = t >= t[0] + transient - 1e-12
    if not after.any():
        after = np.ones_like(t, dtype=bool)
    worst = float(np.max(error[after]))
    return bool(math.isfinite(worst) and worst <= bound), worst


def execute_run(spec: RunSpec, archive: bytes | None = None) -> dict[str, Any]:
    """Run one co-simulation (in a worker process) and measure it.

    Returns ``{"record": dict, "signals": {name: array}}``: the record is JSON-serialisable
    (status "ok" or "failed", failure kind, one-line message, boundedness, metrics, wall
    time); the signals are the error signals and time on the analysis grid, up to where the
    run got. Never raises for a failing run: the failure is in the record.
    """
    from orchestrator.master import Master
    from orchestrator.ssp import read_system

    record: dict[str, Any] = {
        "key": spec.key, "status": "failed", "failure": None, "message": "",
        "completed": False, "t_end": math.nan, "bounded": False,
        "max_tracking_error": math.nan, "wall_time": math.nan, "n_steps": 0,
        "controller_step": None, "metrics": {},
    }
    signals: dict[str, np.ndarray] = {}
    with _RUN_LOCK:
        try:
            system = read_system(_materialize(spec, archive))
            for reference, value in spec.parameters:
                system.set_parameter(reference, value)
            controller = system.components.get(spec.controller)
            if spec.controller_multiple is not None:
                if controller is None:
                    raise StudyError(f"the system has no component '{spec.controller}' to set "
                                     "the controller step of")
                controller.step_multiple = spec.controller_multiple
            if controller is not None:
                record["controller_step"] = controller.step_multiple * spec.step
            master = Master(system, step_size=spec.step, algorithm=spec.algorithm,
                            record=RECORDED)
            result = master.run(stop_time=spec.stop_time)
        except Exception as error:  # set-up errors: bad parameter, missing FMU, ...
            record["failure"] = "setup"
            record["message"] = _one_line(error)
            return {"record": record, "signals": signals}
    data = result.data
    record["wall_time"] = result.wall_time
    record["n_steps"] = result.n_steps
    if len(data):
        record["t_end"] = float(data["time"][-1])
        rows = np.arange(0, len(data), spec.sample_stride)
        if rows[-1] != len(data) - 1:
            rows = np.append(rows, len(data) - 1)
        signals["time"] = np.array(data["time"][rows])
        for column in ERROR_SIGNALS:
            signals[column] = np.array(data[column][rows])
    bounded, worst = boundedness(data, spec.transient, spec.bound)
    record["max_tracking_error"] = worst
    record["completed"] = result.error is None
    if len(data) > 1:
        plant = system.components.get("plant")
        bounds = plant.parameters if plant is not None else {}
        try:
            tau_min, tau_max = float(bounds["tau_min"]), float(bounds["tau_max"])
        except (KeyError, TypeError, ValueError):
            tau_min = tau_max = None
        with np.errstate(all="ignore"):
            record["metrics"] = control_metrics(data, transient=spec.transient,
                                                dt=spec.analysis_dt, tau_min=tau_min,
                                                tau_max=tau_max).as_dict()
    if result.error is not None:
        record["failure"] = "fmu"
        record["message"] = _one_line(result.error)
    elif not bounded:
        record["failure"] = "unbounded"
        record["message"] = (f"unbounded: max |theta - r| = {worst:.4g} rad after "
                             f"t = {spec.transient:g} s exceeds the bound {spec.bound:g} rad")
    else:
        record["status"] = "ok"
        record["bounded"] = True
    return {"record": record, "signals": signals}


# -- the store of finished runs ---------------------------------------------------------------
def jsonable(value: Any) -> Any:
    """NaN and infinities as None (strict JSON), numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def nan_if_none(value: Any) -> Any:
    return math.nan if value is None else value


class RunStore:
    """Finished runs: ``runs.jsonl`` (one JSON line per run) and ``runs/<key>.npz`` (signals).

    A line is appended (and flushed to disk) only after the run's signals are in place, so a
    line always means a complete run; a line cut short by a kill is ignored on loading.
    With ``folder=None`` the store lives in memory only (nothing is resumable).
    """

    def __init__(self, folder: Path | None) -> None:
        self.folder = Path(folder) if folder is not None else None
        self._records: dict[str, dict[str, Any]] = {}
        self._signals: dict[str, dict[str, np.ndarray]] = {}
        self._open_line = False  # the journal ends in a line cut short: start a new one
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._load()

    @property
    def journal(self) -> Path | None:
        return self.folder / "runs.jsonl" if self.folder is not None else None

    def _signal_path(self, key: str) -> Path:
        assert self.folder is not None
        return self.folder / "runs" / f"{key}.npz"

    def _load(self) -> None:
        if self.journal is None or not self.journal.is_file():
            return
        text = self.journal.read_text(encoding="utf-8", errors="replace")
        self._open_line = bool(text) and not text.endswith("\n")
        for line in text.splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a kill
            if not isinstance(record, dict) or "key" not in record:
                continue
            if record.get("has_signals") and not self._signal_path(record["key"]).is_file():
                continue
            self._records[record["key"]] = record

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored record of a run, if it need not run again."""
        record = self._records.get(key)
        if record is None or record.get("failure") == "worker":
            return None
        return record

    def save(self, record: dict[str, Any], signals: dict[str, np.ndarray] | None) -> None:
        """Store a finished run: signals first, then its journal line."""
        record = dict(record)
        record["has_signals"] = bool(signals)
        key = record["key"]
        if self.folder is None:
            self._records[key] = record
            if signals:
                self._signals[key] = signals
            return
        if signals:
            path = self._signal_path(key)
            path.parent.mkdir(parents=True, exist_ok=True)
            staging = path.with_name(f".{key}.tmp.npz")
            with open(staging, "wb") as stream:
                np.savez(stream, **{name.replace(".", "__"): v for name, v in signals.items()})
            os.replace(staging, path)
        line = json.dumps(jsonable(record), sort_keys=True) + "\n"
        if self._open_line:
            line = "\n" + line
            self._open_line = False
        with open(self.journal, "a", encoding="utf-8") as stream:
            stream.write(line)
            stream.flush()
            os.fsync(stream.fileno())
        self._records[key] = record

    def signals(self, key: str) -> dict[str, np.ndarray] | None:
        """The stored signals of a run (None if it has none)."""
        if key in self._signals:
            return self._signals[key]
        if self.folder is None:
            return None
        path = self._signal_path(key)
        if not path.is_file():
            return None
        with np.load(path) as archive:
            return {name.replace("__", "."): archive[name] for name in archive.files}


def content_digest(path: Path) -> str:
    """Content hash of an archive, or of every file of an unpacked SSP folder."""
    digest = hashlib.sha256()
    if path.is_file() and path.suffix.lower() != ".ssd":
        files = [path]
        base = path.parent
    else:
        base = path if path.is_dir() else path.parent
        files = sorted(p for p in base.rglob("*") if p.is_file())
    for file in files:
        digest.update(str(file.relative_to(base)).encode("utf-8"))
        with open(file, "rb") as stream:
            for chunk in iter(lambda s=stream: s.read(1 << 20), b""):
                digest.update(chunk)
    return digest.hexdigest()


@dataclass
class Batch:
    """What :func:`execute` did: records by key, and how many ran now or came from the store."""

    records: dict[str, dict[str, Any]]
    executed: int
    reused: int


def execute(specs: Iterable[RunSpec], store: RunStore, executor=None, workers: int | None = None,
            progress: Callable[[float], None] | None = None, keep_signals: bool = True,
            task: Callable[[RunSpec, bytes | None], dict[str, Any]] | None = None) -> Batch:
    """Run the specs the store lacks (longest first), storing each as it ends.

    ``executor``: an orchestrator.executor.Executor; by default a local pool of ``workers``
    processes is started for the missing runs and closed afterwards. ``task``: the function
    that runs one spec in a worker (default :func:`execute_run`; an importable module-level
    function returning ``{"record": ..., "signals": ...}``).
    """
    from orchestrator.executor import LocalExecutor, TaskFailure

    unique: dict[str, RunSpec] = {}
    for spec in specs:
        unique.setdefault(spec.key, spec)
    records = {}
    missing = []
    for key, spec in unique.items():
        stored = store.get(key)
        if stored is not None:
            records[key] = stored
        else:
            missing.append(spec)
    reused = len(records)
    missing.sort(key=lambda s: -s.cost)
    total = sum(s.cost for s in unique.values()) or 1.0
    done = sum(unique[k].cost for k in records)
    if progress is not None:
        progress(done / total)
    if missing:
        own = executor is None
        if own:
            executor = LocalExecutor(min(workers or os.cpu_count() or 1, len(missing)))
        try:
            shared = None
            if executor.ships_shared:
                archives = {s.ssp for s in missing}
                if len(archives) != 1 or Path(next(iter(archives))).is_dir() \
                        or Path(next(iter(archives))).suffix.lower() == ".ssd":
                    raise StudyError("a Dask study ships the system to the workers: give one "
                                     ".ssp archive")
                shared = Path(next(iter(archives))).read_bytes()
            for index, outcome in executor.map(task or execute_run, missing, shared):
                spec = missing[index]
                if isinstance(outcome, TaskFailure):
                    outcome = {"record": {"key": spec.key, "status": "failed",
                                          "failure": "worker", "message": outcome.message,
                                          "completed": False, "bounded": False,
                                          "metrics": {}}, "signals": {}}
                record = outcome["record"]
                record["spec"] = spec.identity()
                store.save(record, outcome["signals"] if keep_signals else None)
                records[spec.key] = record
                done += spec.cost
                if progress is not None:
                    progress(done / total)
        finally:
            if own:
                executor.close()
    return Batch(records, executed=len(missing), reused=reused)


# -- the study -------------------------------------------------------------------------------
@dataclass
class StudyConfig:
    """A step-size study: the grid and the analysis settings (see the module doc)."""

    ssp: Path
    steps: list[float]
    algorithms: list[str] = field(default_factory=lambda: list(ALGORITHMS))
    controller_steps: list[float] | None = None
    controller: str = "controller"
    stop_time: float | None = None
    reference_step: float | None = None
    reference_algorithm: str = "gauss-seidel"
    transient: float | None = None
    bound: float = 1.0
    error_grid: float | None = None
    analysis_dt: float = 1e-3
    parameters: dict[str, ParameterValue] = field(default_factory=dict)


def step_multiple_of(controller_step: float, step: float, what: str) -> int:
    ratio = controller_step / step
    multiple = round(ratio)
    if multiple < 1 or abs(ratio - multiple) > 1e-9 * max(1.0, ratio):
        raise StudyError(f"controller step {controller_step:g} s is not an integer multiple of "
                         f"the {what} {step:g} s")
    return multiple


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


def plan_study(config: StudyConfig) -> StudyPlan:
    """Check the configuration and lay out every run; raises StudyError (one line)."""
    from orchestrator.ssp import read_system

    path = Path(config.ssp)
    if not path.exists():
        raise StudyError(f"{path}: no such file or folder")
    if not config.steps:
        raise StudyError("no steps: give --steps H1 H2 ...")
    steps = sorted({float(h) for h in config.steps})
    if any(not (h > 0 and math.isfinite(h)) for h in steps):
        raise StudyError("steps must be positive numbers")
    for algorithm in [*config.algorithms, config.reference_algorithm]:
        if algorithm not in ALGORITHMS:
            raise StudyError(f"unknown algorithm '{algorithm}': choose {' or '.join(ALGORITHMS)}")
    system = read_system(path)
    stop_time = config.stop_time if config.stop_time is not None else system.stop_time
    if stop_time is None or not stop_time > system.start_time:
        raise StudyError("no stop time: give --stop-time or set the DefaultExperiment")
    if steps[-1] > stop_time - system.start_time:
        raise StudyError(f"step {steps[-1]:g} s is longer than the run ({stop_time:g} s)")
    for reference in config.parameters:
        component = reference.partition(".")[0]
        if component not in system.components:
            raise StudyError(f"--set {reference}: the system has no component '{component}'")
    transient = config.transient if config.transient is not None else 0.25 * (
        stop_time - system.start_time)
    reference_step = config.reference_step if config.reference_step is not None \
        else steps[0] / 10.0
    if not reference_step > 0:
        raise StudyError(f"reference step {reference_step:g} must be positive")
    if config.error_grid is not None and not config.error_grid > 0:
        raise StudyError("the error grid step must be positive")
    if not config.analysis_dt > 0:
        raise StudyError("the analysis grid step must be positive")
    controller_steps = None
    if config.controller_steps is not None:
        if config.controller not in system.components:
            raise StudyError(f"--controller-steps: the system has no component "
                             f"'{config.controller}'")
        controller_steps = sorted({float(c) for c in config.controller_steps})
    digest = content_digest(path)
    base = RunSpec(ssp=str(path.resolve()), ssp_digest=digest, algorithm="gauss-seidel",
                   step=steps[0], stop_time=float(stop_time), transient=float(transient),
                   bound=float(config.bound), analysis_dt=float(config.analysis_dt),
                   controller=config.controller,
                   parameters=tuple(sorted(config.parameters.items())))
    grid: list[tuple[float | None, RunSpec]] = []
    references: dict[float | None, RunSpec] = {}
    groups: list[float | None] = controller_steps if controller_steps is not None else [None]
    for group in groups:
        ref_multiple = None if group is None else step_multiple_of(group, reference_step,
                                                            "reference step")
        references[group] = replace(base, algorithm=config.reference_algorithm,
                                    step=float(reference_step),
                                    controller_multiple=ref_multiple)
        for algorithm in config.algorithms:
            for h in steps:
                multiple = None if group is None else step_multiple_of(group, h, "macro step")
                grid.append((group, replace(base, algorithm=algorithm, step=h,
                                            controller_multiple=multiple)))
    return StudyPlan(config, float(system.start_time), float(stop_time), float(transient),
                     float(reference_step), grid, references)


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
            grid_step: float, t0: float = 0.0) -> dict[str, float]:
    """Max and RMS of (signal - reference) for each error signal, on t0 + k grid_step up to
    where both signals reach (values at the grid times by linear interpolation, which returns
    the samples themselves where the grid meets them)."""
    out = {}
    for name in ERROR_SIGNALS.values():
        out[f"error_{name}_max"] = math.nan
        out[f"error_{name}_rms"] = math.nan
    if not signals or not reference or "time" not in signals or "time" not in reference:
        return out
    if len(signals["time"]) == 0 or len(reference["time"]) == 0:
        return out
    t_end = min(float(signals["time"][-1]), float(reference["time"][-1]))
    grid = analysis_grid(t0, t_end, grid_step)
    for column, name in ERROR_SIGNALS.items():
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
RUN_COLUMNS = ["algorithm", "step", "controller_step", "status", "failure", "bounded",
               "max_tracking_error"] + [f"error_{n}_{m}" for n in ERROR_SIGNALS.values()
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
        """The fitted order of one algorithm (and controller step)."""
        for row in self.orders:
            if (row["algorithm"], row["signal"], row["measure"]) == (algorithm, signal, measure) \
                    and _same(row["controller_step"], controller_step):
                return row["order"]
        raise KeyError(f"no order for {algorithm}, {signal} {measure}, controller step "
                       f"{controller_step}")

    def boundary(self, algorithm: str, controller_step: float | None = None) -> dict[str, Any]:
        """The stability boundary of one algorithm (and controller step)."""
        for row in self.boundaries:
            if row["algorithm"] == algorithm and _same(row["controller_step"], controller_step):
                return row
        raise KeyError(f"no boundary for {algorithm}, controller step {controller_step}")

    def groups(self) -> list[tuple[str, float | None]]:
        """(algorithm, controller step group) pairs in grid order."""
        seen: list[tuple[str, float | None]] = []
        for row in self.runs:
            pair = (row["algorithm"], row["group"])
            if pair not in seen:
                seen.append(pair)
        return seen

    def to_json(self) -> dict[str, Any]:
        return jsonable({"config": self.config, "definitions": DEFINITIONS,
                          "runs": self.runs, "references": self.references,
                          "orders": self.orders, "boundaries": self.boundaries,
                          "executed": self.executed, "reused": self.reused,
                          "wall_time": self.wall_time})


def _same(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def _row(spec: RunSpec, record: dict[str, Any], group: float | None) -> dict[str, Any]:
    row = {"algorithm": spec.algorithm, "step": spec.step,
           "controller_step": record.get("controller_step"), "group": group,
           "status": record.get("status"), "failure": record.get("failure"),
           "bounded": bool(record.get("bounded")),
           "max_tracking_error": nan_if_none(record.get("max_tracking_error")),
           "wall_time": nan_if_none(record.get("wall_time")),
           "message": record.get("message", ""), "key": spec.key}
    for name in METRIC_UNITS:
        row[name] = nan_if_none((record.get("metrics") or {}).get(name))
    return row


def run_study(config: StudyConfig, out: Path | None = None, executor=None,
              workers: int | None = None,
              progress: Callable[[float], None] | None = None) -> StudyResult:
    """Run (or resume, from ``out``/runs.jsonl) a step-size study and analyse it."""
    start = wallclock.perf_counter()
    plan = plan_study(config)
    store = RunStore(out)
    specs = list(plan.references.values()) + [spec for _, spec in plan.grid]
    batch = execute(specs, store, executor=executor, workers=workers, progress=progress)
    references = []
    ref_signals = {}
    for group, spec in plan.references.items():
        record = batch.records[spec.key]
        ref_signals[group] = store.signals(spec.key) if record.get("status") == "ok" else None
        references.append(_row(spec, record, group))
    rows = []
    grid_step, exact = error_grid(plan)
    t0 = plan.start_time
    for group, spec in plan.grid:
        record = batch.records[spec.key]
        row = _row(spec, record, group)
        signals = store.signals(spec.key) if record.get("completed") else None
        row.update(compare(signals, ref_signals[group], grid_step, t0))
        rows.append(row)
    for row in rows:  # column order: RUN_COLUMNS, metrics, the rest
        ordered = {c: row[c] for c in RUN_COLUMNS}
        ordered.update({c: row[c] for c in METRIC_UNITS})
        ordered.update({c: v for c, v in row.items() if c not in ordered})
        row.clear()
        row.update(ordered)
    orders = []
    boundaries = []
    pairs = []
    for row in rows:
        if (row["algorithm"], row["group"]) not in pairs:
            pairs.append((row["algorithm"], row["group"]))
    for algorithm, group in pairs:
        members = [r for r in rows if r["algorithm"] == algorithm and _same(r["group"], group)]
        good = [r for r in members if r["status"] == "ok"]
        for name in ERROR_SIGNALS.values():
            for measure in ("rms", "max"):
                slope, intercept, n = fit_order([r["step"] for r in good],
                                                [r[f"error_{name}_{measure}"] for r in good])
                used = [r["step"] for r in good
                        if math.isfinite(r[f"error_{name}_{measure}"])
                        and r[f"error_{name}_{measure}"] > 0]
                orders.append({"algorithm": algorithm, "controller_step": group,
                               "signal": name, "measure": measure, "order": slope,
                               "intercept": intercept, "points": n,
                               "step_min": min(used) if used else None,
                               "step_max": max(used) if used else None})
        boundary = stability_boundary([r["step"] for r in members],
                                      [r["status"] == "ok" for r in members])
        boundaries.append({"algorithm": algorithm, "controller_step": group, **boundary})
    summary = {"ssp": str(config.ssp), "steps": sorted({float(h) for h in config.steps}),
               "algorithms": list(config.algorithms),
               "controller_steps": (sorted({float(c) for c in config.controller_steps})
                                    if config.controller_steps is not None else None),
               "controller": config.controller, "stop_time": plan.stop_time,
               "reference_step": plan.reference_step,
               "reference_algorithm": config.reference_algorithm,
               "transient": plan.transient, "bound": config.bound,
               "error_grid": grid_step, "error_grid_exact": exact,
               "analysis_dt": config.analysis_dt,
               "parameters": dict(config.parameters)}
    return StudyResult(summary, rows, references, orders, boundaries, batch.executed,
                       batch.reused, wallclock.perf_counter() - start)


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """Rows of dicts as a CSV file (union of the keys, first row's order first)."""
    columns: list[str] = []
    for row in rows:
        for column in row:
            if column not in columns:
                columns.append(column)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_value(row.get(c)) for c in columns])
    return path


def write_results(result: StudyResult, out: Path) -> list[Path]:
    """results.csv (one row per grid run) and results.json (everything) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_table(result.runs, out / "results.csv")]
    json_path = out / "results.json"
    json_path.write_text(json.dumps(result.to_json(), indent=1) + "\n", encoding="utf-8")
    paths.append(json_path)
    return paths


def summary_lines(result: StudyResult) -> list[str]:
    """A few lines for the terminal: orders, boundaries, failures, runs executed/reused."""
    lines = []
    for algorithm, group in result.groups():
        label = algorithm + ("" if group is None else f", controller step {group:g} s")
        order = result.order(algorithm, controller_step=group)
        boundary = result.boundary(algorithm, group)
        stable, unstable = boundary["largest_bounded_step"], boundary["smallest_unbounded_step"]
        if unstable is not None:
            kind = next(r["failure"] for r in result.runs if r["algorithm"] == algorithm
                        and _same(r["group"], group) and _same(r["step"], unstable))
            kind = "unbounded" if kind == "unbounded" else f"failed: {kind} error"
        if unstable is None:
            where = f"bounded at every step up to {stable:g} s"
        elif stable is None:
            where = f"not bounded already at {unstable:g} s ({kind})"
        else:
            where = f"bounded up to {stable:g} s, not at {unstable:g} s ({kind})"
        lines.append(f"{label}: order {order:.3f} (RMS theta error), {where}")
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
