"""An in-process component: a Python object with ``do_step(t, h)`` behind the instance
interface the master steps (flexcosim.master.fmu_instance's, the part the stepping loops,
exchanges, extrapolators and the adaptive loop call).

The object's connectors are attributes named as the replaced component's variables
(flexcosim.system.replacement.in_process_interface): before each step the master sets the
inputs as attributes, calls ``do_step(t, h)``, and reads the outputs as attributes after it;
no output depends directly on an input (they are read after the step, as a sampled-data
controller's). Each run steps its own ``copy.deepcopy`` of the object given, so a study's
runs start alike and the caller's object is left as it was. The state of the adaptive loop's
rollback is a deepcopy of the run's object, or the object's own ``get_state()`` /
``set_state(state)`` where it has both. An exception raised by the object ends the run as a
failed FMU call does: a ``CosimError`` naming the component, the call and the time. The
compiled stepping core calls FMI functions and cannot call Python: a system with an
in-process component steps on the Python loop (flexcosim.master.execution).
See docs/cosimulation.md#bring-your-own-controller.
"""

from __future__ import annotations

import copy
import ctypes
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from flexcosim.master.fmu_instance import CosimError
from flexcosim.messages import one_line
from flexcosim.system.model import Component

#: the FMI version an in-process component reports (the compiled core and the FMI 2.0-only
#: features look at it)
IN_PROCESS = "python"


class _Calls:
    """The few facts of an FMI version the master asks an instance's ``calls`` for."""

    version = IN_PROCESS

    @staticmethod
    def name(call: str) -> str:
        return call

    @staticmethod
    def status(status: int) -> str:
        return {0: "ok", 3: "error"}.get(status, str(status))


@dataclass(frozen=True)
class _Output:
    """An output as ModelStructure/Outputs lists it: no direct dependency on an input."""

    variable: Any
    dependencies: list = field(default_factory=list)


@dataclass(frozen=True)
class _CoSimulation:
    canGetAndSetFMUstate: bool = True
    canInterpolateInputs: bool = False
    maxOutputDerivativeOrder: int = 0
    modelIdentifier: str = "python"


@dataclass(frozen=True)
class _Description:
    """The model description the master reads of an instance (variables, outputs)."""

    modelName: str
    modelVariables: list
    outputs: list
    coSimulation: _CoSimulation = _CoSimulation()
    fmiVersion: str = IN_PROCESS


class PythonComponent:
    """One in-process component of a system, with FmuInstance's interface to the master."""

    def __init__(self, component: Component) -> None:
        self.name = component.name
        self.component = component
        self.model = component.implementation
        self.variables = dict(component.interface or {})
        outputs = [v for v in self.variables.values() if v.causality == "output"]
        self.md = _Description(type(self.model).__name__, list(self.variables.values()),
                               [_Output(v) for v in outputs])
        self.calls = _Calls()
        self.unzip_dir = f"{IN_PROCESS}:{id(self)}"  # its own "FMU" for the release rules
        self.log: list[str] = []
        self.failed = self.fatal = False
        self.time = 0.0
        self.object = self.model
        self._failure: tuple[str, str] | None = None
        self._states: dict[int, object] = {}
        self.prepare([], [])

    # -- life cycle --------------------------------------------------------------------------
    def instantiate(self, start_time: float, stop_time: float | None) -> None:
        """The run's own copy of the object (``copy.deepcopy``), at ``start_time``."""
        self.object = copy.deepcopy(self.model)
        self.time = start_time

    def enter_initialization_mode(self) -> None:
        pass

    def exit_initialization_mode(self) -> None:
        pass

    def terminate(self) -> None:
        self._states.clear()

    def set_start_value(self, name: str, value: Any) -> None:
        """An input's value before the run (a parameter binding on an input)."""
        setattr(self.object, name, value)

    # -- the hot path --------------------------------------------------------------------------
    def prepare(self, inputs: list[str], outputs: list[str]) -> None:
        """The value arrays (ctypes doubles, as an FMU instance's) and the per-step calls."""
        self.input_names, self.output_names = list(inputs), list(outputs)
        self.n_inputs, self.n_outputs = len(inputs), len(outputs)
        self.input_values = (ctypes.c_double * self.n_inputs)()
        self.output_values = (ctypes.c_double * self.n_outputs)()
        self.input_refs = (ctypes.c_uint * self.n_inputs)(*range(self.n_inputs))
        self.output_refs = (ctypes.c_uint * self.n_outputs)(*range(self.n_outputs))
        self.step_start, self.step_length = ctypes.c_double(), ctypes.c_double()
        self.set_inputs_call = self._guarded("setting the inputs", self._write_inputs)
        self.get_outputs_call = self._guarded("reading the outputs", self._read_outputs)
        self.do_step_call = self._guarded("do_step", self._step)

    def _write_inputs(self) -> None:
        target, values = self.object, self.input_values
        for i, name in enumerate(self.input_names):
            setattr(target, name, values[i])

    def _read_outputs(self, names: list[str] | None = None, values=None) -> None:
        source = self.object
        names, values = (self.output_names, self.output_values) if names is None else (names, values)
        for i, name in enumerate(names):
            values[i] = float(getattr(source, name))

    def _step(self) -> None:
        if self.object.do_step(self.step_start.value, self.step_length.value) is False:
            raise RuntimeError("do_step returned False")

    def _guarded(self, call: str, action: Callable[[], None]) -> Callable[[], int]:
        """``action`` as a call returning a status (0, or 3 with the exception kept)."""

        def guarded() -> int:
            try:
                action()
            except Exception as error:
                self._failure = (call, f"{type(error).__name__}: {one_line(error)}")
                return 3
            return 0

        return guarded

    def check(self, call: str, status: int, time: float | None = None) -> None:
        """Raise the CosimError of the failed call (the object's exception in one line)."""
        if status != 0:
            self.failed = True
            what, detail = self._failure or (call, "failed")
            self.log.append(detail)
            raise CosimError(self.name, what, time, detail)

    def set_inputs(self) -> None:
        if self.n_inputs:
            self.check("setting the inputs", self.set_inputs_call(), self.time)

    def get_outputs(self) -> None:
        if self.n_outputs:
            self.check("reading the outputs", self.get_outputs_call(), self.time)

    def make_subset_reader(self, names: list[str]):
        """(read, values, refs) for the outputs ``names`` (Gauss-Seidel's partial reads)."""
        values = (ctypes.c_double * len(names))()
        refs = (ctypes.c_uint * len(names))(*range(len(names)))
        call = self._guarded("reading the outputs", lambda: self._read_outputs(names, values))

        def read() -> None:
            self.check("reading the outputs", call(), self.time)

        return read, values, refs

    def do_step(self, time: float, step: float) -> None:
        self.step_start.value, self.step_length.value = time, step
        self.check("do_step", self.do_step_call(), time)
        self.time = time + step

    def get_real(self, names: list[str]) -> list[float]:
        return [float(getattr(self.object, name)) for name in names]

    # -- state (the adaptive loop's rollback) ------------------------------------------------
    can_get_and_set_state = True

    def get_state(self, state: ctypes.c_void_p | None = None) -> ctypes.c_void_p:
        """The object's state under the handle ``state`` (a new handle if None)."""
        state = state if state is not None else ctypes.c_void_p()
        own = getattr(self.object, "get_state", None)
        self._states[id(state)] = own() if callable(own) and hasattr(self.object, "set_state") \
            else copy.deepcopy(self.object)
        return state

    def set_state(self, state: ctypes.c_void_p) -> None:
        saved = self._states[id(state)]
        if callable(getattr(self.object, "set_state", None)) and hasattr(self.object, "get_state"):
            self.object.set_state(saved)
        else:
            self.object = copy.deepcopy(saved)

    def free_state(self, state: ctypes.c_void_p) -> None:
        self._states.pop(id(state), None)
