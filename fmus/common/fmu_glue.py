"""FMI glue shared by every flexcosim FMU: variables from one table, checks, state, errors.

The thin layer between an FMU's pure modules and pythonfmu's ``Fmi2Slave``, written once. It
registers the adapter's variables and its declared parameters (flexcosim_parameters), takes
the parameters' start values from the FMU's resources/start_values.json, checks the parameters
when initialisation ends, refuses misuse (a fixed parameter set afterwards, a doStep at
another time or too small to advance it, non-finite inputs), computes outputs lazily (an
input setter marks them stale, an output getter refreshes them once), saves and restores the
whole state, and reports every error through ``fail`` (docs/hosting.md). ``flexcosim
build`` ships it inside each FMU as ``flexcosim_<folder>_glue``: all pythonfmu FMUs in one
process share one interpreter, so the name is FMU-specific.

A failing call raises an exception; the binary as flexcosim build patches it
(flexcosim.packaging.pythonfmu_patch) returns it to the host as fmi2Error and keeps the instance
intact. After a non-recoverable failure (a step that stopped half-way) doStep is refused
until the host restores a state (fmi2SetFMUstate) or resets the instance. pythonfmu forwards
log messages only to hosts that turned logging on, so ``fail`` writes them to stderr as well.
"""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from typing import Any

import flexcosim_parameters as declared
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class Variable:
    """One FMI variable of a flexcosim FMU: the single declaration of its name and meaning.

    ``kind``: "Real", "Integer" or "Boolean" (the pythonfmu type). ``causality``: parameter,
    calculatedParameter, input, output or local. ``depends_on`` (outputs only): the inputs the
    output depends on directly (direct feedthrough). ``parameter``: the declaration of a
    parameter (type, range, enumeration items), which the build writes to modelDescription.xml.
    """

    __slots__ = (
        "causality",
        "depends_on",
        "description",
        "kind",
        "name",
        "parameter",
        "start",
        "unit",
        "variability",
    )

    def __init__(
        self,
        name: str,
        causality: str,
        unit: str,
        description: str,
        start: float | int = 0.0,
        kind: str = "Real",
        variability: str | None = None,
        depends_on: tuple[str, ...] = (),
        parameter: declared.Parameter | None = None,
    ) -> None:
        self.name = name
        self.parameter = parameter
        self.kind = kind
        self.causality = causality
        if variability is None:
            variability = {
                "parameter": "fixed",
                "calculatedParameter": "fixed",
                "input": "continuous" if kind == "Real" else "discrete",
                "output": "continuous" if kind == "Real" else "discrete",
                "local": "continuous",
            }[causality]
        self.variability = variability
        self.unit = unit
        self.description = description
        self.start = start
        self.depends_on = depends_on


class FmiCallError(RuntimeError):
    """A failed FMI call, already reported (logged and written to stderr) by ``fail``."""


def _kind(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return type(value).__name__
    if isinstance(value, (int, float)):
        return "number" if math.isfinite(value) else "non-finite number"
    return type(value).__name__


#: The key of the state _fmu_state_from_bytes returns for data it cannot read.
UNREADABLE_STATE = "unreadable"

#: The phases of FMI 2.0's co-simulation state machine the glue keeps (part of the state, so
#: that a state restored into a fresh instance continues from where it was taken).
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = (
    "instantiated", "initializationMode", "stepMode", "terminated")
PHASES = (INSTANTIATED, INITIALIZATION, STEP, TERMINATED)


def state_problem(state: Any, current: dict[str, Any]) -> str | None:
    """None if ``state`` has the layout of ``current`` (a state of this FMU), else what
    differs; the model's part is checked when it is restored."""
    if isinstance(state, dict) and UNREADABLE_STATE in state:
        return str(state[UNREADABLE_STATE])
    if not isinstance(state, dict) or set(state) != set(current):
        return f"expected an object with {', '.join(sorted(current))}"
    variables = state["variables"]
    if not isinstance(variables, dict) or set(variables) != set(current["variables"]):
        return "its variables are not this FMU's parameters and inputs"
    for name, value in [*variables.items(), ("time", state["time"])]:
        wanted = _kind(current["variables"].get(name, current["time"]))
        if _kind(value) != wanted:
            return f"{name} is {_kind(value)}, expected {wanted}"
    if not isinstance(state["model_started"], bool) or \
            not isinstance(state["model"], dict if state["model_started"] else type(None)):
        return "model_started and model do not fit"
    if state["phase"] not in PHASES or state["model_started"] != (
            state["phase"] in (STEP, TERMINATED)):
        return "its phase and its model do not fit"
    return None


def parameter_variables(parameters: tuple[declared.Parameter, ...]) -> tuple[Variable, ...]:
    """The FMI variables of declared parameters (an Enumeration is set as an Integer)."""
    kinds = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
    variables = []
    for p in parameters:
        kind = kinds[p.type]
        start = float(p.default) if kind == "Real" else bool(p.default) if kind == "Boolean" \
            else int(p.default)
        variables.append(Variable(p.name, "parameter", p.unit if kind == "Real" else "",
                                  p.description, start, kind=kind, parameter=p))
    return tuple(variables)


#: A doStep must start at the FMU's time within this fraction of max(|t|, h) (rounding of the
#: host's time arithmetic).
COMMUNICATION_POINT_TOLERANCE = 1e-9

_VARIABLE_CLASSES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "calculatedParameter": Fmi2Causality.calculatedParameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
}
_VARIABILITY = {
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
    "continuous": Fmi2Variability.continuous,
    "discrete": Fmi2Variability.discrete,
}


def reported(method: Any) -> Any:
    """``method`` (an FMI hook pythonfmu's binary calls) with any exception that ``fail`` did
    not report turned into ``fail``'s one line (and standard error), so that a failed call
    says why in the glue's words; the patched binary then adds no line of its own
    (flexcosim.packaging.pythonfmu_patch)."""
    @functools.wraps(method)
    def hook(self: FlexcosimSlave, *args: Any) -> Any:
        try:
            return method(self, *args)
        except FmiCallError:
            raise
        except Exception as error:  # a defect: report it, the host goes on
            self.fail(f"{method.__name__} failed: {type(error).__name__}: {error}")
    return hook


#: The hooks pythonfmu's binary calls by name on an instance, but for the per-step ones
#: (do_step, get_real, set_real: the wrapper costs about a microsecond a call), which report
#: their expected errors through ``fail`` themselves; an unexpected exception there still
#: reaches the host, as the binary's line with the exception's repr.
_HOOKS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode",
          "terminate", "get_integer", "get_boolean", "get_string", "set_integer", "set_boolean",
          "set_string", "_get_fmu_state", "_set_fmu_state")


class FlexcosimSlave(Fmi2Slave):
    """Base of the flexcosim FMU adapters.

    Subclasses set ``VARIABLES`` (a tuple of ``Variable``, the parameters' from
    ``parameter_variables``), ``PARAMETERS`` and ``PARAMETER_RULES`` (the declarations the
    parameter values are checked against when initialisation ends) and implement:

    - ``start_model(values)``: build the model and its initial state from valid parameters;
    - ``compute_outputs(time) -> sequence``: every output (and calculated parameter) for the
      current state and inputs, in the order they are declared in ``VARIABLES``;
    - ``advance(time, step)``: advance the internal state from time to time + step;
    - ``model_state() -> dict`` and ``restore_model_state(dict)``: the internal state.

    Inputs and parameters are plain attributes named like the variables (set by the FMI
    setters); outputs are stored in ``self.output_values`` (a tuple in ``output_order``).
    """

    author = "flexcosim"
    license = "MIT"
    copyright = "Copyright (c) 2026 the flexcosim authors"
    version = "0.1.0"

    VARIABLES: tuple[Variable, ...] = ()
    PARAMETERS: tuple[declared.Parameter, ...] = ()
    PARAMETER_RULES: tuple[declared.CrossRule, ...] = ()

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._leave_sys_path()
        self.failure: str | None = None  # the message of a non-recoverable failure
        self.parameter_names = tuple(
            v.name for v in self.VARIABLES if v.causality == "parameter"
        )
        self.input_names = tuple(v.name for v in self.VARIABLES if v.causality == "input")
        self.output_values: tuple = ()
        self.output_order: list[str] = []  # outputs and calculated parameters, declared order
        self.outputs_stale = True
        self.model_started = False
        self.fmi_phase = INSTANTIATED
        self.time = 0.0
        self.output_names_declared = frozenset(
            v.name for v in self.VARIABLES if v.causality in ("output", "calculatedParameter"))
        for var in self.VARIABLES:
            self.register_declared(var)
        self.apply_declared_starts()
        self._index_real_variables()

    # -- registration ----------------------------------------------------------------------
    def register_declared(self, var: Variable) -> None:
        """Register one declared variable with pythonfmu, with the getter/setter it needs."""
        name = var.name
        causality = var.causality
        if causality in ("parameter", "input"):
            self.__dict__[name] = var.start

            def getter(name: str = name) -> Any:
                return self.__dict__[name]

            def setter(value: Any, name: str = name, fixed: bool = causality == "parameter") -> None:
                if fixed and self.model_started:
                    self.refuse_fixed_parameter(name)
                self.__dict__[name] = value
                self.outputs_stale = True

        else:
            position = len(self.output_order)
            self.output_order.append(name)

            def getter(position: int = position) -> Any:
                if self.outputs_stale:
                    self.refresh_outputs()
                return self.output_values[position]

            setter = None
        cls = _VARIABLE_CLASSES[var.kind]
        options: dict[str, Any] = {
            "causality": _CAUSALITY[causality],
            "variability": _VARIABILITY[var.variability],
            "description": var.description,
            "getter": getter,
            "setter": setter,
        }
        if causality == "calculatedParameter":
            options["initial"] = Fmi2Initial.calculated
        self.register_variable(cls(name, **options), nested=False)

    def apply_declared_starts(self) -> None:
        """Parameters start from this FMU's declared starts, in resources/start_values.json.

        ``flexcosim build`` writes that file from the FMU's modelDescription.xml (an archive's
        copy declares the archive's values there), into resources/, which every host
        extracts: so the values the FMU uses when nobody sets them are the ones it declares,
        however it was unpacked. Inside an FMU (pythonfmu's slavemodule.txt beside it) a
        missing or unreadable file fails fmi2Instantiate with the reason; the adapter made
        outside an FMU (by pythonfmu's builder, or a test) keeps the declarations' defaults.
        """
        if not self.resources or not os.path.isfile(os.path.join(self.resources, "slavemodule.txt")):
            return
        kinds = {v.name: v.kind for v in self.VARIABLES if v.causality == "parameter"}
        path = os.path.join(self.resources, declared.START_VALUES_FILE)
        try:
            with open(path, encoding="utf-8") as file:
                starts = declared.read_start_values(file.read(), kinds)
        except (OSError, ValueError) as error:
            self.fail(f"fmi2Instantiate: the parameters' start values cannot be read from {path}: "
                      f"{error}")
        self.__dict__.update(starts)

    # -- the per-step FMI calls, faster than pythonfmu's generic loops --------------------------
    def _index_real_variables(self) -> None:
        """Tables of the fast get/set path: value reference -> Real value, output names.

        ``_settable_reals`` is the table of the current mode: inputs and parameters until
        initialisation ends, the inputs only after (fixed parameters are refused then).
        """
        self._real_values: dict[int, float] = {}
        self._real_inputs_and_parameters: dict[int, str] = {}
        self._real_inputs: dict[int, str] = {}
        self._output_references: list[int] = []  # value references in output_order
        for variable in self.vars.values():
            if not isinstance(variable, Real):
                continue
            vr = variable.value_reference
            if variable.name in self.output_names_declared:
                self._output_references.append(vr)
                self._real_values[vr] = 0.0
            else:
                self._real_inputs_and_parameters[vr] = variable.name
                if variable.name in self.input_names:
                    self._real_inputs[vr] = variable.name
                self._real_values[vr] = self.__dict__[variable.name]
        self._settable_reals = self._real_inputs_and_parameters
        self._output_vr_set = frozenset(self._output_references)

    def set_started(self, started: bool) -> None:
        """Enter (True) or leave (False) the stepping mode, where fixed parameters are refused."""
        self.model_started = started
        self._settable_reals = self._real_inputs if started else self._real_inputs_and_parameters

    def refuse_fixed_parameter(self, name: str) -> None:
        """Fail a set of a fixed parameter after initialisation, its value unchanged."""
        self.fail(f"parameter {name} is fixed: it can be set only before initialisation ends "
                  f"(value {self.__dict__[name]!r} kept)")

    def get_real(self, vrs: list[int]) -> list[float]:
        """fmi2GetReal: refresh the outputs once if needed, then one dict lookup per value."""
        if self.outputs_stale and not self._output_vr_set.isdisjoint(vrs):
            self.refresh_outputs()
        values = self._real_values
        try:
            return [values[vr] for vr in vrs]
        except KeyError:
            bad = next(vr for vr in vrs if vr not in values)
            self.fail(f"Variable with valueReference={bad} is not of type Real!")

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """fmi2SetReal of Real inputs and parameters (outputs cannot be set)."""
        names = self._settable_reals
        try:  # all or nothing: every reference is checked before anything is set
            targets = [names[vr] for vr in vrs]
        except KeyError:
            bad = next(vr for vr in vrs if vr not in names)
            if bad in self._real_inputs_and_parameters:
                self.refuse_fixed_parameter(self._real_inputs_and_parameters[bad])
            if bad not in self._real_values:
                self.fail(f"Variable with valueReference={bad} is not of type Real!")
            self.fail(f"Variable with valueReference={bad} is not a settable Real")
        table = self._real_values
        attributes = self.__dict__
        for vr, name, value in zip(vrs, targets, values):
            attributes[name] = value
            table[vr] = value
        self.outputs_stale = True

    def _discrete_variables(self, vrs: list[int], settable: bool) -> list[Any]:
        """The Integer or Boolean variables of ``vrs`` (the C build keeps both in one table,
        and so do its messages), each checked (settable: an input, or a parameter before
        initialisation ends) before any is used; else the call fails naming the first bad one."""
        found = []
        for vr in vrs:
            var = self.vars.get(vr)
            if not isinstance(var, (Integer, Boolean)):
                self.fail(f"Variable with valueReference={vr} is not of type Integer!")
            if settable and var.setter is None:
                self.fail(f"Variable with valueReference={vr} is not a settable Integer")
            if settable and self.model_started and var.name in self.parameter_names:
                self.refuse_fixed_parameter(var.name)
            found.append(var)
        return found

    def get_integer(self, vrs: list[int]) -> list[int]:
        return [int(var.getter()) for var in self._discrete_variables(vrs, False)]

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return [bool(var.getter()) for var in self._discrete_variables(vrs, False)]

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        for var, value in zip(self._discrete_variables(vrs, True), values):
            var.setter(bool(value) if isinstance(var, Boolean) else int(value))

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        for var, value in zip(self._discrete_variables(vrs, True), values):
            var.setter(bool(value) if isinstance(var, Boolean) else int(value))

    def get_string(self, vrs: list[int]) -> list[str]:
        if vrs:
            self.fail(f"Variable with valueReference={vrs[0]} is not of type String!")
        return []

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        if vrs:
            self.fail(f"Variable with valueReference={vrs[0]} is not of type String!")

    # -- values ----------------------------------------------------------------------------
    def parameter_values(self) -> dict[str, Any]:
        """The current parameter values by name."""
        return {name: self.__dict__[name] for name in self.parameter_names}

    def _leave_sys_path(self) -> None:
        """Remove the resources folder pythonfmu put on sys.path for this instance.

        pythonfmu's binary inserts it before importing the FMU's modules, once per instance,
        and never removes it; the modules are imported by now and import nothing later. (At
        build time pythonfmu's builder instantiates the class from a folder it removes itself,
        one without slavemodule.txt.)
        """
        if self.resources in sys.path and os.path.isfile(os.path.join(self.resources, "slavemodule.txt")):
            sys.path.remove(self.resources)

    def fail(self, message: str, recoverable: bool = True) -> None:
        """Log ``message`` at fmi2Error and make the current FMI call return fmi2Error.

        ``recoverable``: the instance is unchanged and the host may go on (a bad argument);
        otherwise (the state may be half-updated) doStep is refused until fmi2SetFMUstate or
        fmi2Reset. pythonfmu forwards log messages to the host only when the host turned
        logging on (fmi2Instantiate's loggingOn or fmi2SetDebugLogging); so that the reason
        reaches the user of a host that did not, the line also goes to standard error.
        """
        text = f"{self.modelName} '{self.instance_name}': {message}"
        if not recoverable:
            self.failure = message
        # pythonfmu passes both to the host's logger as its printf format, with no argument
        # (FMI 2.0, 2.1.5): a '%' goes as "%%", so that a host formatting it gets the text
        # the native FMUs pass as "%s" and the line (docs/hosting.md#misuse-and-errors).
        for_logger = text.replace("%", "%%")
        self.log(for_logger, Fmi2Status.error)
        print(text, file=sys.stderr, flush=True)
        raise FmiCallError(for_logger)

    def ensure_started(self) -> None:
        """Build the model from the current parameters if not done yet (or still in init)."""
        if self.model_started:
            return
        values = self.parameter_values()
        problems = declared.validate(self.PARAMETERS, values, self.PARAMETER_RULES, self.modelName)
        if problems:
            self.fail("; ".join(problems))
        self.start_model(values)

    def refresh_outputs(self) -> None:
        """Recompute every output for the current state and inputs."""
        if not self.model_started:
            # Initialisation mode: outputs follow the parameters set so far.
            self.ensure_started()
        try:
            values = self.output_values = tuple(self.compute_outputs(self.time))
        except (ArithmeticError, ValueError) as error:
            self.fail(f"outputs at t = {self.time!r} s failed: {error}")
        self._real_values.update(zip(self._output_references, values))
        self.outputs_stale = False

    def check_inputs(self, time: float) -> None:
        """Fail with a message naming the variable and the time if an input is not finite."""
        values = self.__dict__
        for name in self.input_names:
            value = values[name]
            if value - value != 0.0:  # NaN or infinity (and cheaper than math.isfinite)
                self.fail(f"input {name} = {value} is not finite at t = {time!r} s")

    # -- FMI hooks --------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: Any = None, tolerance: Any = None) -> None:
        if self.fmi_phase != INSTANTIATED:
            self.fail("fmi2SetupExperiment called after initialisation started")
        self.time = start_time

    def enter_initialization_mode(self) -> None:
        if self.fmi_phase != INSTANTIATED:
            self.fail("fmi2EnterInitializationMode called twice or after initialisation")
        self.fmi_phase = INITIALIZATION
        self.set_started(False)
        self.outputs_stale = True

    def exit_initialization_mode(self) -> None:
        if self.fmi_phase != INITIALIZATION:
            self.fail("fmi2ExitInitializationMode called outside initialisation mode")
        self.set_started(False)
        self.ensure_started()
        self.set_started(True)
        self.fmi_phase = STEP
        self.outputs_stale = True

    def terminate(self) -> None:
        self.fmi_phase = TERMINATED

    def refuse_step(self, current_time: float, step_size: float) -> None:
        """Fail with the reason a doStep cannot be taken (``do_step`` found one)."""
        if self.fmi_phase != STEP:
            self.fail("doStep called after fmi2Terminate" if self.fmi_phase == TERMINATED
                      else "doStep called before initialisation ended")
        if self.failure is not None:
            self.fail(f"doStep refused until fmi2SetFMUstate or fmi2Reset, after: {self.failure}")
        if not 0.0 < step_size < math.inf:
            self.fail(f"communication step size {step_size} at t = {current_time!r} s: must be > 0")
        if not abs(current_time - self.time) <= COMMUNICATION_POINT_TOLERANCE * max(
                abs(self.time), step_size):
            self.fail(f"doStep at t = {current_time!r} s: the communication point must be the "
                      f"FMU's current time t = {self.time!r} s")
        if current_time + step_size == current_time:
            self.fail(f"communication step size {step_size} at t = {current_time!r} s is too "
                      "small to advance the time")

    def do_step(self, current_time: float, step_size: float) -> bool:
        # One test on the hot path: started, 0 < h < inf, at the FMU's time, advancing it.
        time = self.time
        if not (self.fmi_phase is STEP and self.failure is None and 0.0 < step_size < math.inf
                and abs(current_time - time) <= COMMUNICATION_POINT_TOLERANCE * (
                    step_size if step_size > abs(time) else abs(time))
                and current_time + step_size != current_time):
            self.refuse_step(current_time, step_size)
        self.check_inputs(current_time)
        try:
            self.advance(current_time, step_size)
        except (ArithmeticError, ValueError) as error:
            self.fail(f"step from t = {current_time!r} s failed: {error}", recoverable=False)
        self.time = current_time + step_size
        self.outputs_stale = True
        return True

    def _get_fmu_state(self) -> dict[str, Any]:
        return {
            "variables": {name: self.__dict__[name]
                          for name in self.parameter_names + self.input_names},
            "time": self.time,
            "phase": self.fmi_phase,
            "model_started": self.model_started,
            "model": self.model_state() if self.model_started else None,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        """Restore ``state``; if it cannot be restored, the instance keeps the state it had
        and the call fails with the reason."""
        previous, failure = self._get_fmu_state(), self.failure
        problem = state_problem(state, previous)
        if problem:
            self.fail(f"fmi2SetFMUstate: the state is not one of this FMU's ({problem})")
        try:
            self._restore(state)
        except Exception as error:
            self._restore(previous)
            self.failure = failure
            if isinstance(error, FmiCallError):
                raise
            self.fail(f"fmi2SetFMUstate: the state cannot be restored ({type(error).__name__}: "
                      f"{error})")

    def _restore(self, state: dict[str, Any]) -> None:
        for name, value in state["variables"].items():
            self.__dict__[name] = value
        for vr, name in self._real_inputs_and_parameters.items():
            self._real_values[vr] = self.__dict__[name]
        self.time = state["time"]
        self.failure = None
        self.set_started(False)
        if state["model_started"]:
            self.ensure_started()
            self.restore_model_state(state["model"])
            self.set_started(True)
        self.fmi_phase = PHASES[PHASES.index(state["phase"])]  # the constant itself (do_step's `is`)
        self.outputs_stale = True

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        """A serialised state (fmi2DeSerializeFMUstate). pythonfmu calls this on the class, so
        there is no instance to report through: data that is not JSON becomes a state that
        fmi2SetFMUstate refuses, saying why (as it refuses JSON that is not a state of this FMU)."""
        try:
            return json.loads(bytes(data).decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as error:
            return {UNREADABLE_STATE: f"not the JSON this FMU writes: {error}"}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Every hook of an adapter reports its exceptions (``reported``)."""
        super().__init_subclass__(**kwargs)
        for name in _HOOKS:
            method = getattr(cls, name)
            if not hasattr(method, "__wrapped__"):
                setattr(cls, name, reported(method))

    # -- to be implemented by the adapter ---------------------------------------------------
    def start_model(self, values: dict[str, Any]) -> None:
        raise NotImplementedError

    def compute_outputs(self, time: float) -> tuple:
        raise NotImplementedError

    def advance(self, time: float, step: float) -> None:
        raise NotImplementedError

    def model_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def restore_model_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError
