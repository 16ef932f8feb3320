"""Run machinery shared by step-size studies, sweeps and robustness maps.

A *run* is one co-simulation of an SSP system, fully described by a :class:`RunSpec` (archive
content hash, coupling algorithm, step, stop time, overridden parameters, analysis settings,
and which components play the plant, controller and reference :class:`Roles`). The public API:

- :class:`Roles`, :meth:`Roles.for_system`: the components' roles, by default the components
  named plant/controller/reference, else the one whose FMU declares the role's signals;
- :class:`RunSpec`: what a run is; its :attr:`RunSpec.key` (a hash of its identity) names it;
- :func:`execute_run`: run one spec in this process and measure it (never raises for a run
  that fails: the failure is in the record);
- :class:`RunStore`: finished runs on disk, resumable: ``runs.jsonl`` plus ``runs/<key>.npz``;
- :func:`execute`: run the specs a store lacks on an orchestrator.executor.Executor,
  storing each as it ends, and return a :class:`Batch` of records by key;
- :func:`interruptible`, :class:`Interrupted` (orchestrator.interruption): SIGINT/SIGTERM as
  a flag the executors' waiting loops check, raised there as an exception that :func:`execute`
  answers by stopping the workers (finished runs stay stored);
- :func:`content_digest`, :func:`write_table`, :func:`write_json`, :func:`jsonable`: the
  identity of an archive and the writing of result tables.

The checks before anything runs (options, output folder, limits) are in orchestrator.checks.

A run is **bounded** when it reaches the stop time with every FMU call returning fmi2OK and
every recorded value finite, and max |theta - r| after the transient window stays below the
bound (docs/cosimulation.md).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.files import atomic_file, write_atomically
from orchestrator.interruption import Interrupted, interruptible  # noqa: F401 (public API)
from orchestrator.messages import one_line
from orchestrator.metrics import METRIC_UNITS, control_metrics
from orchestrator.system import ParameterValue, System

#: Stored signals keep about one sample per STORE_DT (runs with longer steps keep every point).
STORE_DT = 1e-3

#: Bump when the meaning of a stored run changes, so that old runs.jsonl lines are not reused.
STORE_VERSION = 1

#: The plant signals every run stores (the step-size study compares them with its reference).
STORED_PLANT_SIGNALS = ("theta", "dtheta", "tip_deflection")


class SetupError(ValueError):
    """A study, sweep or map that cannot be set up: the message is one line for the command line."""


# -- roles -------------------------------------------------------------------------------------
#: The outputs that identify each role's FMU when no component has the role's name.
ROLE_SIGNATURES = {"plant": ("theta", "tau_applied"), "controller": ("u", "e"),
                   "reference": ("r",)}


@dataclass(frozen=True)
class Roles:
    """Which component is the plant, the controller and the reference of a system."""

    plant: str = "plant"
    controller: str = "controller"
    reference: str = "reference"

    @classmethod
    def for_system(cls, system: System, **given: str | None) -> Roles:
        """The roles in ``system``: each given name (which must exist), else the component of
        the role's name, else the one component whose FMU has the role's outputs."""
        from orchestrator.ssp import fmu_variables

        names = {}
        for role, signature in ROLE_SIGNATURES.items():
            name = given.get(role)
            if name is not None:
                if name not in system.components:
                    raise SetupError(f"--{role} {name}: the system has no component '{name}' "
                                     f"(components: {', '.join(system.components)})")
            elif role in system.components:
                name = role
            else:
                found = [n for n, c in system.components.items()
                         if set(signature) <= {v.name for v in fmu_variables(c.fmu).values()
                                               if v.causality == "output"}]
                if len(found) != 1:
                    raise SetupError(f"no component plays the {role}: name it with --{role} "
                                     f"(components: {', '.join(system.components)})")
                name = found[0]
            names[role] = name
        return cls(**names)

    def recorded(self) -> list[str]:
        """The columns every run records, in this system's component names."""
        p, c, r = self.plant, self.controller, self.reference
        return [f"{r}.r", f"{p}.theta", f"{p}.dtheta", f"{p}.tip_deflection",
                f"{p}.tau_applied", f"{p}.Omega", f"{c}.u", f"{c}.e", f"{c}.Omega_hat",
                f"{c}.theta_hat"]

    def stored(self) -> list[str]:
        """The columns stored in runs/<key>.npz (with ``time``)."""
        return [f"{self.plant}.{name}" for name in STORED_PLANT_SIGNALS]


# -- one run -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run; its :attr:`key` identifies it in the store.

    ``ssp`` is where the archive is read (not part of the key: ``ssp_digest``, the hash of its
    content, is). ``controller_multiple``: the controller component's step multiple (its
    sample time is ``controller_multiple * step``); None keeps the system's own.
    ``parameters``: ``(component.variable, value)`` overrides, sorted.
    """

    ssp: str
    ssp_digest: str
    algorithm: str
    step: float
    stop_time: float
    transient: float
    bound: float
    analysis_dt: float = 1e-3
    roles: Roles = Roles()
    controller_multiple: int | None = None
    parameters: tuple[tuple[str, ParameterValue], ...] = ()
    extrapolation: int = 0
    input_derivatives: bool = False

    def identity(self) -> dict[str, Any]:
        """The fields that make a run what it is (the key is their hash). Default roles keep
        the identity of runs stored before roles existed (only the controller was named), and
        extrapolation 0 that of runs stored before extrapolation existed."""
        identity = {f.name: getattr(self, f.name) for f in fields(self)
                    if f.name not in ("ssp", "roles", "extrapolation", "input_derivatives")}
        if self.extrapolation:
            identity["extrapolation"] = self.extrapolation
        if self.input_derivatives:
            identity["input_derivatives"] = True
        identity["controller"] = self.roles.controller
        if (self.roles.plant, self.roles.reference) != (Roles.plant, Roles.reference):
            identity["roles"] = asdict(self.roles)
        identity["parameters"] = [list(p) for p in self.parameters]
        identity["version"] = STORE_VERSION
        return identity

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
    def n_steps(self) -> float:
        """Macro steps of the run (a float: it may be absurdly large before it is checked)."""
        return self.stop_time / self.step

    @property
    def cost(self) -> float:
        """Estimated cost in macro steps (plus set-up), to order and weigh the runs."""
        return self.n_steps + 2000.0


_RUN_LOCK = threading.Lock()  # one run at a time per process (Dask workers with threads)

#: The last lines of what the FMUs printed on standard error that a run record keeps.
LOG_LINES = 40


@contextlib.contextmanager
def captured_stderr() -> Iterator[list[str]]:
    """Hold what is written to this process's standard error (file descriptor 2: FMU code in
    Python or C alike) and give it as lines when the block ends: in a study or sweep, FMU
    messages belong in the run's record, not on the terminal between progress updates."""
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(sink.read().decode("utf-8", errors="replace").splitlines())


def _materialize(spec: RunSpec, archive: bytes | None) -> str:
    """The path to read the system from: the shipped archive's bytes, written once per
    worker machine (content-addressed), or the spec's own path."""
    if archive is None:
        return spec.ssp
    target = (Path(tempfile.gettempdir()) / "flexcosim-shipped"
              / f"{spec.ssp_digest}{Path(spec.ssp).suffix or '.ssp'}")
    if not target.is_file():
        write_atomically(target, archive)
    return str(target)


@contextlib.contextmanager
def guarded_run() -> Iterator[list[str]]:
    """The frame of one run in a worker: one run at a time per process, its FMU messages
    captured (the lines are given when the block ends)."""
    with _RUN_LOCK, captured_stderr() as log:
        yield log


def spec_system(spec: RunSpec, archive: bytes | None = None) -> System:
    """The system of a run: the spec's archive read (from ``archive``'s bytes on a worker
    that cannot see the path) with the spec's parameters set."""
    from orchestrator.ssp import read_system

    system = read_system(_materialize(spec, archive))
    for reference, value in spec.parameters:
        system.set_parameter(reference, value)
    return system


def boundedness(data: np.ndarray, transient: float, bound: float,
                roles: Roles = Roles()) -> tuple[bool, float]:
    """(bounded, max |theta - r| after the transient) of recorded rows (see the module doc)."""
    if len(data) == 0:
        return False, math.nan
    t = data["time"]
    error = np.abs(data[f"{roles.plant}.theta"] - data[f"{roles.reference}.r"])
    after = t >= t[0] + transient - 1e-12
    if not after.any():
        after = np.ones_like(t, dtype=bool)
    worst = float(np.max(error[after]))
    return bool(math.isfinite(worst) and worst <= bound), worst


#: The final share of a run over which the drift of the adaptive gain is measured.
TREND_WINDOW = 0.25


def run_measures(data: np.ndarray, roles: Roles) -> dict[str, float]:
    """Measures beside the control metrics (nan where the run does not record the signal):
    the largest adaptive gain ``theta_hat``, its drift (least-squares slope over the final
    TREND_WINDOW of the run [1/s]), and the largest |applied torque|."""
    names = set(data.dtype.names or ())
    out = {"max_theta_hat": math.nan, "theta_hat_trend": math.nan,
           "max_abs_tau_applied": math.nan}
    gain, torque = f"{roles.controller}.theta_hat", f"{roles.plant}.tau_applied"
    with np.errstate(all="ignore"):
        if gain in names and len(data):
            out["max_theta_hat"] = float(np.max(data[gain]))
            t = data["time"]
            last = t >= t[-1] - TREND_WINDOW * (t[-1] - t[0])
            if np.count_nonzero(last) >= 2 and np.all(np.isfinite(data[gain][last])):
                out["theta_hat_trend"] = float(np.polyfit(t[last], data[gain][last], 1)[0])
        if torque in names and len(data):
            out["max_abs_tau_applied"] = float(np.max(np.abs(data[torque])))
    return out


def _recordable(system: System, columns: list[str]) -> list[str]:
    """The columns whose component exists and whose FMU has a Real variable of that name."""
    from orchestrator.ssp import fmu_variables

    kept = []
    for column in columns:
        component, _, variable = column.partition(".")
        if component in system.components:
            declared = fmu_variables(system.components[component].fmu).get(variable)
            if declared is not None and declared.type == "Real":
                kept.append(column)
    return kept


def _new_record(spec: RunSpec) -> dict[str, Any]:
    return {"key": spec.key, "status": "failed", "failure": None, "message": "",
            "completed": False, "t_end": math.nan, "bounded": False,
            "max_tracking_error": math.nan, "wall_time": math.nan, "n_steps": 0,
            "controller_step": None, "metrics": {}}


def execute_run(spec: RunSpec, archive: bytes | None = None) -> dict[str, Any]:
    """Run one co-simulation (in a worker process) and measure it.

    Returns ``{"record": dict, "signals": {name: array}}``: the record is JSON-serialisable
    (status "ok" or "failed", failure kind, one-line message, boundedness, metrics, wall
    time); the signals are ``time`` and :meth:`Roles.stored`, thinned to about one sample per
    STORE_DT, up to where the run got. Never raises for a failing run: the failure is in the
    record. ``archive``: the .ssp's bytes when the spec's path is not valid here (Dask).
    """
    from orchestrator.master import Master

    roles = spec.roles
    record = _new_record(spec)
    signals: dict[str, np.ndarray] = {}
    result = None
    with guarded_run() as log:
        try:
            system = spec_system(spec, archive)
            controller = system.components.get(roles.controller)
            if spec.controller_multiple is not None:
                if controller is None:
                    raise SetupError(f"the system has no component '{roles.controller}' to set "
                                     "the controller step of")
                controller.step_multiple = spec.controller_multiple
            if controller is not None:
                record["controller_step"] = controller.step_multiple * spec.step
            master = Master(system, step_size=spec.step, algorithm=spec.algorithm,
                            record=_recordable(system, roles.recorded()),
                            extrapolation=spec.extrapolation,
                            input_derivatives=spec.input_derivatives)
            result = master.run(stop_time=spec.stop_time)
        except Exception as error:  # set-up errors: bad parameter, missing FMU, ...
            record["failure"] = "setup"
            record["message"] = one_line(error)
    record["log"] = log[-LOG_LINES:]
    if result is not None:
        _measure(spec, system, result, record, signals)
    return {"record": record, "signals": signals}


def _measure(spec: RunSpec, system: System, result: Any, record: dict[str, Any],
             signals: dict[str, np.ndarray]) -> None:
    """Fill ``record`` and ``signals`` from a finished (or failed) Master run."""
    roles = spec.roles
    data = result.data
    record["wall_time"] = result.wall_time
    record["n_steps"] = result.n_steps
    if len(data):
        record["t_end"] = float(data["time"][-1])
        rows = np.arange(0, len(data), spec.sample_stride)
        if rows[-1] != len(data) - 1:
            rows = np.append(rows, len(data) - 1)
        signals["time"] = np.array(data["time"][rows])
        for column in roles.stored():
            signals[column] = np.array(data[column][rows])
    bounded, worst = boundedness(data, spec.transient, spec.bound, roles)
    record["max_tracking_error"] = worst
    record["completed"] = result.error is None
    if len(data) > 1:
        plant = system.components.get(roles.plant)
        bounds = plant.parameters if plant is not None else {}
        try:
            tau_min, tau_max = float(bounds["tau_min"]), float(bounds["tau_max"])
        except (KeyError, TypeError, ValueError):
            tau_min = tau_max = None
        with np.errstate(all="ignore"):
            metrics = control_metrics(data, transient=spec.transient, dt=spec.analysis_dt,
                                      tau_min=tau_min, tau_max=tau_max,
                                      prefix=(roles.plant, roles.controller, roles.reference))
        record["metrics"] = metrics.as_dict()
    record["measures"] = run_measures(data, roles)
    if result.error is not None:
        record["failure"] = "fmu"
        record["message"] = one_line(result.error)
    elif not bounded:
        record["failure"] = "unbounded"
        record["message"] = (f"unbounded: max |theta - r| = {worst:.4g} rad after "
                             f"t = {spec.transient:g} s exceeds the bound {spec.bound:g} rad")
    else:
        record["status"] = "ok"
        record["bounded"] = True


# -- the store of finished runs -----------------------------------------------------------------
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


def metric_columns(record: dict[str, Any], measures: tuple[str, ...] = ()) -> dict[str, Any]:
    """A run's control metrics (every METRIC_UNITS name) and the chosen ``measures`` as table
    columns, NaN where the run has none."""
    metrics = record.get("metrics") or {}
    found = record.get("measures") or {}
    return {**{name: nan_if_none(metrics.get(name)) for name in METRIC_UNITS},
            **{name: nan_if_none(found.get(name)) for name in measures}}


class RunStore:
    """Finished runs: ``runs.jsonl`` (one JSON line per run) and ``runs/<key>.npz`` (signals).

    A run's signals are written atomically and fsynced before its journal line is appended
    (and fsynced), so a line always means a complete run; a line cut short by a kill is
    ignored on loading. With ``folder=None`` the store lives in memory only. Runs are added
    to a folder by one process at a time (:func:`hold_store`, in :func:`execute`) and, given
    ``kind``, a folder holds the runs of one kind of batch (:func:`claim_store_kind`).
    """

    def __init__(self, folder: Path | None,
                 notice: Callable[[str], None] | None = None, kind: str | None = None) -> None:
        self.folder = Path(folder) if folder is not None else None
        self.notice = notice or _print_notice
        self._records: dict[str, dict[str, Any]] = {}
        self._signals: dict[str, dict[str, np.ndarray]] = {}
        self._open_line = False  # the journal ends in a line cut short: start a new one
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._load()
            if kind is not None:
                claim_store_kind(self.folder, kind, self._records.values())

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
            self._records[record["key"]] = record

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored record of a run, if it need not run again: not a worker's death, and its
        signals readable (a damaged or missing file is reported in one line, and the run is
        redone)."""
        record = self._records.get(key)
        if record is None or record.get("failure") == "worker":
            return None
        if record.get("has_signals") and self.folder is not None:
            problem = self._signal_problem(key)
            if problem is not None:
                self.notice(f"{self._signal_path(key)}: {problem}; its run is done again")
                del self._records[key]
                return None
        return record

    def _signal_problem(self, key: str) -> str | None:
        """Why the stored signals of ``key`` cannot be used, or None."""
        path = self._signal_path(key)
        if not path.is_file():
            return "missing"
        try:
            with np.load(path) as archive:
                for name in archive.files:
                    archive[name]
        except Exception as error:  # BadZipFile, EOFError, ValueError, OSError, ...
            return f"damaged ({one_line(error, with_type=True)})"
        return None

    def save(self, record: dict[str, Any], signals: dict[str, np.ndarray] | None) -> None:
        """Store a finished run: signals first (atomically, on disk), then its journal line."""
        record = dict(record)
        record["has_signals"] = bool(signals)
        key = record["key"]
        if self.folder is None:
            self._records[key] = record
            if signals:
                self._signals[key] = signals
            return
        if signals:
            with atomic_file(self._signal_path(key)) as stream:
                np.savez(stream, **{name.replace(".", "__"): v for name, v in signals.items()})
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


def hold_store(folder: Path | None) -> int | None:
    """Hold ``folder``'s store for this process while runs are added to it (a POSIX lock on
    ``.lock`` inside, until :func:`release_store` or the process dies, however it dies): two
    batches appending to one runs.jsonl at once would run the same runs twice. A SetupError
    if another process holds it; the descriptor to release otherwise (None: nothing held)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no POSIX locks on this system
        return None
    if folder is None:
        return None
    descriptor = os.open(Path(folder) / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.lockf(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(descriptor)
        raise SetupError(f"--out {folder}: another flexcosim is writing its runs there now; "
                         "wait for it to end or give another --out") from None
    return descriptor


def release_store(descriptor: int | None) -> None:
    """Let other processes add runs to the store again (:func:`hold_store`)."""
    if descriptor is not None:
        os.close(descriptor)


#: The file naming the kind of batch whose runs a store holds.
KIND_FILE = ".kind"


def _inferred_kind(records: Iterable[dict[str, Any]]) -> str | None:
    """The kind of a store written before it named its kind, from its first record."""
    for record in records:
        if "bounded" not in record:
            return "robustness"
        return "study" if record.get("has_signals") else "sweep"
    return None


def claim_store_kind(folder: Path, kind: str, records: Iterable[dict[str, Any]]) -> None:
    """Mark ``folder`` as holding the runs of a ``kind`` batch (study, sweep, robustness);
    a SetupError if it holds another kind's runs (their records are not of the same form)."""
    marker = Path(folder) / KIND_FILE
    held = marker.read_text().strip() if marker.is_file() else _inferred_kind(records)
    if held is not None and held != kind:
        raise SetupError(f"--out {folder}: holds the runs of a {held}, not of a {kind}; "
                         f"give the {kind} its own --out")
    if not marker.is_file():
        write_atomically(marker, f"{kind}\n".encode())


def _print_notice(line: str) -> None:
    print(line, file=sys.stderr)


def content_digest(path: Path, exclude: Path | None = None) -> str:
    """Content hash of an archive, or of every file of an unpacked SSP folder (an .ssd: of its
    folder). Files under ``exclude`` (the output folder of the study itself, when it lies
    inside the SSP folder) and hidden files are left out, so that what a study writes never
    changes its identity."""
    digest = hashlib.sha256()
    path = Path(path)
    if path.is_file() and path.suffix.lower() != ".ssd":
        files = [path]
        base = path.parent
    else:
        base = path if path.is_dir() else path.parent
        skip = Path(exclude).resolve() if exclude is not None else None
        files = sorted(p for p in base.rglob("*") if p.is_file()
                       and not any(part.startswith(".") for part in p.relative_to(base).parts)
                       and not (skip is not None and p.resolve().is_relative_to(skip)))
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


def _worker_failure(spec: RunSpec, message: str) -> dict[str, Any]:
    record = _new_record(spec)
    record.update(failure="worker", message=message)
    return {"record": record, "signals": {}}


def _shared_archive(specs: list[RunSpec]) -> bytes:
    """The bytes of the one .ssp archive a remote executor ships to its workers."""
    archives = {s.ssp for s in specs}
    path = Path(next(iter(archives)))
    if len(archives) != 1 or path.is_dir() or path.suffix.lower() == ".ssd":
        raise SetupError("a Dask study ships the system to the workers: give one .ssp archive")
    return path.read_bytes()


def execute(specs: Iterable[RunSpec], store: RunStore, executor=None, workers: int | None = None,
            progress: Callable[[float], None] | None = None, keep_signals: bool = True,
            on_record: Callable[[RunSpec, dict[str, Any]], None] | None = None,
            task: Callable[[RunSpec, bytes | None], dict[str, Any]] | None = None) -> Batch:
    """Run the specs the store lacks (longest first), storing each as it ends.

    ``executor``: an orchestrator.executor.Executor; by default a local pool of ``workers``
    processes is started for the missing runs and closed afterwards. ``progress`` is called
    with the done fraction of the estimated cost; ``on_record`` with each new run's spec and
    record. ``keep_signals=False`` stores records only. On an interruption (any exception,
    :class:`Interrupted` included) the executor's workers are stopped at once; every run
    stored so far stays, and the next call with the same store runs only the rest. ``task``:
    the function that runs one spec in a worker (default :func:`execute_run`; an importable
    module-level function returning ``{"record": ..., "signals": ...}``, e.g. a robustness
    map's).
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
        lock = hold_store(store.folder)
        own = executor is None
        if own:
            executor = LocalExecutor(min(workers or os.cpu_count() or 1, len(missing)))
        try:
            shared = _shared_archive(missing) if executor.ships_shared else None
            for index, outcome in executor.map(task or execute_run, missing, shared):
                spec = missing[index]
                if isinstance(outcome, TaskFailure):
                    outcome = _worker_failure(spec, outcome.message)
                record = outcome["record"]
                record["spec"] = spec.identity()
                store.save(record, outcome["signals"] if keep_signals else None)
                records[spec.key] = record
                done += spec.cost
                if on_record is not None:
                    on_record(spec, record)
                if progress is not None:
                    progress(done / total)
        except BaseException:
            executor.abort()
            raise
        finally:
            release_store(lock)
            if own:
                executor.close()
    return Batch(records, executed=len(missing), reused=reused)


# -- tables ------------------------------------------------------------------------------------
def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """Rows of dicts as a CSV file (union of the keys, first row's order first), atomically."""
    columns: list[str] = []
    for row in rows:
        for column in row:
            if column not in columns:
                columns.append(column)
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_value(row.get(c)) for c in columns])
    return write_atomically(path, text.getvalue().encode("utf-8"))


def write_json(data: Any, path: Path) -> Path:
    """``data`` (made strict JSON by :func:`jsonable`) as an indented JSON file, atomically."""
    return write_atomically(path, (json.dumps(jsonable(data), indent=1) + "\n").encode("utf-8"))
