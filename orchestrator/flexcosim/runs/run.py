"""One run of a batch: what it is (RunSpec), its execution in this process and its measures."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import sys
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.analysis.metrics import control_metrics
from flexcosim.files import write_atomically
from flexcosim.master.execution import Master
from flexcosim.master.fmu_instance import reuse_instances
from flexcosim.messages import one_line
from flexcosim.runs.records import RunOutcome, RunRecord
from flexcosim.runs.replacements import apply_replacements
from flexcosim.runs.setup import Roles, SetupError
from flexcosim.runs.store import STORE_VERSION
from flexcosim.system.model import ParameterValue, System
from flexcosim.system.replacement import component_variables
from flexcosim.system.system_cache import read_kept

#: Stored signals keep about one sample per STORE_DT (runs with longer steps keep every point).
STORE_DT = 1e-3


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
    roles: Roles = Roles()  # noqa: RUF009 (Roles is a frozen dataclass)
    controller_multiple: int | None = None
    parameters: tuple[tuple[str, ParameterValue], ...] = ()
    extrapolation: int = 0
    input_derivatives: bool = False
    #: components replaced by other FMUs or in-process objects (flexcosim.runs.replacements)
    replacements: tuple[Any, ...] = ()

    def identity(self) -> dict[str, Any]:
        """The fields that make a run what it is (the key is their hash). Default roles keep
        the identity of runs stored before roles existed (only the controller was named), and
        extrapolation 0 that of runs stored before extrapolation existed."""
        identity = {f.name: getattr(self, f.name) for f in fields(self)
                    if f.name not in ("ssp", "roles", "extrapolation", "input_derivatives",
                                      "replacements")}
        if self.extrapolation:
            identity["extrapolation"] = self.extrapolation
        if self.input_derivatives:
            identity["input_derivatives"] = True
        if self.replacements:
            identity["replace"] = [[r.component, r.digest] for r in self.replacements]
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
    that cannot see the path; once per worker process, each run on its own copy:
    flexcosim.system.system_cache.read_kept), its components replaced as the spec says, with
    the spec's parameters set."""

    system = read_kept(_materialize(spec, archive), spec.ssp_digest)
    apply_replacements(system, spec.replacements)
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
    """The columns whose component exists and has a Real variable of that name (its FMU's,
    or an in-process component's interface)."""

    kept = []
    variables: dict[str, Any] = {}  # per component, looked up once (not once per column)
    for column in columns:
        component, _, variable = column.partition(".")
        if component in system.components:
            if component not in variables:
                variables[component] = component_variables(system, component)
            declared = variables[component].get(variable)
            if declared is not None and declared.type == "Real":
                kept.append(column)
    return kept


def new_record(spec: RunSpec) -> RunRecord:
    return {"key": spec.key, "status": "failed", "failure": None, "message": "",
            "completed": False, "t_end": math.nan, "bounded": False,
            "max_tracking_error": math.nan, "wall_time": math.nan, "n_steps": 0,
            "controller_step": None, "metrics": {}}


def execute_run(spec: RunSpec, archive: bytes | None = None) -> RunOutcome:
    """Run one co-simulation (in a worker process) and measure it.

    Returns ``{"record": dict, "signals": {name: array}}``: the record is JSON-serialisable
    (status "ok" or "failed", failure kind, one-line message, boundedness, metrics, wall
    time); the signals are ``time`` and :meth:`Roles.stored`, thinned to about one sample per
    STORE_DT, up to where the run got. Never raises for a failing run: the failure is in the
    record. ``archive``: the .ssp's bytes when the spec's path is not valid here (Dask).
    """
    reuse_instances(True)  # a batch: each instance is reset and kept for the worker's next run
    roles = spec.roles
    record = new_record(spec)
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


def _measure(spec: RunSpec, system: System, result: Any, record: RunRecord,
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
