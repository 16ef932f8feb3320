"""What differs between FMI 2.0 and FMI 3.0 co-simulation for the master: one table each.

The master (flexcosim.master.fmu_instance.FmuInstance) calls an FMU's functions through its own
ctypes loader (flexcosim.master.fmu_binary), for FMI 2.0 and FMI 3.0 FMUs alike. Everything
else is one code path: the master speaks FMI
2.0's type names (an FMI 3.0 description read here calls Float64 Real and Int32 Integer), and
an ``FmiCalls`` gives the version's function names and the argument lists that differ (FMI 3.0's
getters and setters take the number of values; its doStep answers through four pointers; it
has no SetupExperiment, the start time goes to EnterInitializationMode; its logger has no
varargs). docs/hosting.md, "FMI 3.0".
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: FMI 3.0 variable types under the FMI 2.0 names the master uses
FMI3_AS_FMI2_TYPES = {"Float64": "Real", "Int32": "Integer"}


def master_type(fmi_type: str) -> str:
    """The master's (FMI 2.0's) name of a variable type: Float64 is Real, Int32 Integer."""
    return FMI3_AS_FMI2_TYPES.get(fmi_type, fmi_type)


def read_description(path: str | Path) -> Any:
    """FMPy's model description of an FMU (file or extracted folder's modelDescription.xml),
    with FMI 3.0's Float64 and Int32 variables typed Real and Integer, as the master reads
    FMI 2.0's (an FMI 3.0 Enumeration stays an Enumeration)."""
    from fmpy import read_model_description  # FMPy only where a description is read

    md = read_model_description(str(path), validate=False)
    for variable in md.modelVariables:
        variable.type = master_type(variable.type)
    return md


@dataclass(frozen=True)
class FmiCalls:
    """The function names and call shapes of one FMI version."""

    version: str
    names: dict[str, str]  # the master's name of a call -> the FMI function
    setters: dict[str, tuple[str, Any]]  # variable type -> (function, ctypes value type)
    status_names: tuple[str, ...]

    def status(self, code: int) -> str:
        return self.status_names[code] if 0 <= code < len(self.status_names) else str(code)

    def name(self, call: str) -> str:
        return self.names[call]


_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

FMI2 = FmiCalls(
    "2.0",
    {"GetReal": "fmi2GetReal", "SetReal": "fmi2SetReal", "DoStep": "fmi2DoStep",
     "EnterInitializationMode": "fmi2EnterInitializationMode",
     "ExitInitializationMode": "fmi2ExitInitializationMode", "Terminate": "fmi2Terminate",
     "FreeInstance": "fmi2FreeInstance", "GetFMUstate": "fmi2GetFMUstate",
     "SetFMUstate": "fmi2SetFMUstate", "FreeFMUstate": "fmi2FreeFMUstate",
     "SerializedFMUstateSize": "fmi2SerializedFMUstateSize",
     "SerializeFMUstate": "fmi2SerializeFMUstate", "Reset": "fmi2Reset"},
    {"Real": ("fmi2SetReal", ctypes.c_double), "Integer": ("fmi2SetInteger", ctypes.c_int),
     "Enumeration": ("fmi2SetInteger", ctypes.c_int), "Boolean": ("fmi2SetBoolean", ctypes.c_int),
     "String": ("fmi2SetString", ctypes.c_char_p)},
    tuple("fmi2" + s for s in _STATUS))

FMI3 = FmiCalls(
    "3.0",
    {"GetReal": "fmi3GetFloat64", "SetReal": "fmi3SetFloat64", "DoStep": "fmi3DoStep",
     "EnterInitializationMode": "fmi3EnterInitializationMode",
     "ExitInitializationMode": "fmi3ExitInitializationMode", "Terminate": "fmi3Terminate",
     "FreeInstance": "fmi3FreeInstance", "GetFMUstate": "fmi3GetFMUState",
     "SetFMUstate": "fmi3SetFMUState", "FreeFMUstate": "fmi3FreeFMUState",
     "SerializedFMUstateSize": "fmi3SerializedFMUStateSize",
     "SerializeFMUstate": "fmi3SerializeFMUState", "Reset": "fmi3Reset"},
    {"Real": ("fmi3SetFloat64", ctypes.c_double), "Integer": ("fmi3SetInt32", ctypes.c_int32),
     "Enumeration": ("fmi3SetInt64", ctypes.c_int64), "Boolean": ("fmi3SetBoolean", ctypes.c_bool),
     "String": ("fmi3SetString", ctypes.c_char_p)},
    tuple("fmi3" + s for s in _STATUS))


def calls_for(md: Any) -> FmiCalls:
    """The calls of the FMU's FMI version (2.0 or 3.0)."""
    return FMI3 if md.fmiVersion.startswith("3.") else FMI2


def values_call(calls: FmiCalls, function: Any, instance: Any, refs: Any, n: int,
                values: Any) -> functools.partial:
    """A pre-bound getter or setter of ``n`` values (FMI 3.0 also passes the count of values)."""
    count = ctypes.c_size_t(n)
    if calls is FMI3:
        return functools.partial(function, instance, refs, count, values, count)
    return functools.partial(function, instance, refs, count, values)


class DoStepAnswers:
    """The four answers of fmi3DoStep, kept for the instance (FMI 3.0 only): the master's FMUs
    never ask for event handling, termination or an early return (hasEventMode and
    mightReturnEarlyFromDoStep are false), so only the status is read."""

    def __init__(self) -> None:
        self.event_handling_needed = ctypes.c_bool()
        self.terminate_simulation = ctypes.c_bool()
        self.early_return = ctypes.c_bool()
        self.last_successful_time = ctypes.c_double()

    def pointers(self) -> tuple:
        return (ctypes.byref(self.event_handling_needed), ctypes.byref(self.terminate_simulation),
                ctypes.byref(self.early_return), ctypes.byref(self.last_successful_time))


def do_step_call(calls: FmiCalls, function: Any, instance: Any, start: ctypes.c_double,
                 length: ctypes.c_double) -> functools.partial:
    """The pre-bound doStep reading ``start`` and ``length`` (noSetFMUStatePriorToCurrentPoint
    true, as before)."""
    if calls is FMI3:
        answers = DoStepAnswers()
        call = functools.partial(function, instance, start, length, ctypes.c_bool(True),
                                 *answers.pointers())
        call.answers = answers  # kept alive with the call
        return call
    return functools.partial(function, instance, start, length, ctypes.c_int(1))


#: The FMI 3.0 logger callback type (fmi3LogMessageCallback: no varargs, a ctypes callback
#: receives it whole) and the NULL intermediate-update callback (providesIntermediateUpdate
#: is false)
FMI3_LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p,
                               ctypes.c_char_p)
NO_INTERMEDIATE_UPDATE = ctypes.CFUNCTYPE(
    None, ctypes.c_void_p, ctypes.c_double, ctypes.c_bool, ctypes.c_bool, ctypes.c_bool,
    ctypes.c_bool, ctypes.POINTER(ctypes.c_bool), ctypes.POINTER(ctypes.c_double))()
