"""FMI glue shared by every flexcosim FMU: variables from one table, checks, state, errors.

The equations live in each FMU's pure modules; this module is the thin layer between them and
pythonfmu's ``Fmi2Slave``, written once. ``flexcosim build`` ships it inside each FMU under a
name of that FMU's own (``flexcosim_<folder>_glue.py``, e.g. ``flexcosim_plant_glue``): all
pythonfmu FMUs in one process share one interpreter, so two FMUs carrying a module of the same
name would collide (design/toolchain.md). The adapters import it under that name.

What the glue does for an adapter that declares ``VARIABLES`` and implements four hooks:

- registers every variable (value references follow the table's order) with getters and
  setters; the build reads the same table for units, descriptions and ModelStructure, so each
  fact is declared once;
- validates every parameter when initialisation ends; a bad one is logged at fmi2Error,
  naming the parameter and its allowed range, and the call fails;
- rejects a NaN or infinite input at a step with a message naming the FMU, the instance, the
  variable and the time;
- computes outputs lazily: a setter of an input marks them stale, a getter of an output
  refreshes them once, so direct-feedthrough outputs always reflect the current inputs;
- saves and restores the whole internal state (fmi2GetFMUstate/SetFMUstate, serialisable).

A failing call raises an exception; the binary as flexcosim build patches it (see
orchestrator.pythonfmu_patch and docs/robustness.md) returns it to the host as fmi2Error and
keeps the instance intact. ``fail`` says whether the instance stays usable: after a
non-recoverable failure (a step that stopped half-way) doStep is refused until the host
restores a state (fmi2SetFMUstate) or resets the instance. pythonfmu forwards log messages only
to hosts that turned logging on, so ``fail`` writes the message to standard error as well.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class Variable:
    """One FMI variable of a flexcosim FMU: the single declaration of its name and meaning.

    ``kind``: "Real" or "Integer". ``causality``: parameter, calculatedParameter, input, output
    or local. ``depends_on`` (outputs only): the names of the inputs the output depends on
    directly (direct feedthrough); an empty tuple means it depends on the state only.
    """

    __slots__ = (
        "causality",
        "depends_on",
        "description",
        "kind",
        "name",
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
    ) -> None:
        self.name = name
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


class FlexcosimSlave(Fmi2Slave):
    """Base of the flexcosim FMU adapters.

    Subclasses set ``VARIABLES`` (a tuple of ``Variable``) and implement:

    - ``check_parameters(values) -> list[str]``: problems with the parameter values;
    - ``start_model(values)``: build the model and its initial state from valid parameters;
    - ``compute_outputs(time) -> sequence``: every output (and calculated parameter) for the
      current state and inputs, in the order they are declared in ``VARIABLES``;
    - ``advance(time, step)``: advance the internal state from time to time + step;
    - ``model_state() -> dict`` and ``restore_model_state(dict)``: the internal state.

    Inputs and parameters are plain attributes named like the variables (set by the FMI
    setters); outputs are stored in ``self.output_values`` (a tuple in ``output_order``).
    """

    VARIABLES: tuple[Variable, ...] = ()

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
        self.time = 0.0
        self.output_names_declared = frozenset(
            v.name for v in self.VARIABLES if v.causality in ("output", "calculatedParameter"))
        for var in self.VARIABLES:
            self.register_declared(var)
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

            def setter(value: Any, name: str = name) -> None:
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
        cls = Real if var.kind == "Real" else Integer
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

    # -- the per-step FMI calls, faster than pythonfmu's generic loops --------------------------
    def _index_real_variables(self) -> None:
        """Tables of the fast get/set path: value reference -> Real value, output names."""
        self._real_values: dict[int, float] = {}
        self._settable_reals: dict[int, str] = {}
        self._output_references: list[int] = []  # value references in output_order
        for variable in self.vars.values():
            if not isinstance(variable, Real):
                continue
            vr = variable.value_reference
            if variable.name in self.output_names_declared:
                self._output_references.append(vr)
                self._real_values[vr] = 0.0
            else:
                self._settable_reals[vr] = variable.name
                self._real_values[vr] = self.__dict__[variable.name]
        self._output_vr_set = frozenset(self._output_references)

    def get_real(self, vrs: list[int]) -> list[float]:
        """fmi2GetReal: refresh the outputs once if needed, then one dict lookup per value."""
        if self.outputs_stale and not self._output_vr_set.isdisjoint(vrs):
            self.refresh_outputs()
        values = self._real_values
        try:
            return [values[vr] for vr in vrs]
        except KeyError:
            bad = next(vr for vr in vrs if vr not in values)
            raise TypeError(f"Variable with valueReference={bad} is not of type Real!") from None

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """fmi2SetReal of Real inputs and parameters (outputs cannot be set)."""
        names = self._settable_reals
        table = self._real_values
        attributes = self.__dict__
        try:
            for vr, value in zip(vrs, values):
                attributes[names[vr]] = value
                table[vr] = value
        except KeyError:
            bad = next(vr for vr in vrs if vr not in names)
            raise TypeError(f"Variable with valueReference={bad} is not a settable Real") from None
        self.outputs_stale = True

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
        self.log(text, Fmi2Status.error)
        print(text, file=sys.stderr, flush=True)
        raise RuntimeError(text)

    def ensure_started(self) -> None:
        """Build the model from the current parameters if not done yet (or still in init)."""
        if self.model_started:
            return
        values = self.parameter_values()
        problems = []
        for name, value in values.items():
            if isinstance(value, float) and not math.isfinite(value):
                problems.append(f"parameter {name} = {value} is not finite")
        if not problems:
            problems = self.check_parameters(values)
        if problems:
            self.fail("; ".join(problems))
        self.start_model(values)

    def refresh_outputs(self) -> None:
        """Recompute every output for the current state and inputs."""
        if not self.model_started:
            # Initialisation mode: outputs follow the parameters set so far.
            self.ensure_started()
            self.model_started = False
        values = self.output_values = tuple(self.compute_outputs(self.time))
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
    def enter_initialization_mode(self) -> None:
        self.model_started = False
        self.outputs_stale = True

    def exit_initialization_mode(self) -> None:
        self.model_started = False
        self.ensure_started()
        self.model_started = True
        self.outputs_stale = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failure is not None:
            self.fail(f"doStep refused until fmi2SetFMUstate or fmi2Reset, after: {self.failure}")
        if not self.model_started:
            self.fail("doStep called before initialisation ended")
        if not 0.0 < step_size < math.inf:
            self.fail(f"communication step size {step_size} at t = {current_time!r} s: must be > 0")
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
            "model_started": self.model_started,
            "model": self.model_state() if self.model_started else None,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        for name, value in state["variables"].items():
            self.__dict__[name] = value
        for vr, name in self._settable_reals.items():
            self._real_values[vr] = self.__dict__[name]
        self.time = state["time"]
        self.failure = None
        self.model_started = False
        if state["model_started"]:
            self.ensure_started()
            self.restore_model_state(state["model"])
            self.model_started = True
        self.outputs_stale = True

    # -- to be implemented by the adapter ---------------------------------------------------
    def check_parameters(self, values: dict[str, Any]) -> list[str]:
        raise NotImplementedError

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
