"""An FMU's shared library loaded with ctypes: the FMI 2.0 co-simulation functions the master
calls, with their C signatures, and the callback types of fmi2Instantiate.

The master calls the FMI functions through ctypes directly (flexcosim.master.fmu_instance); this module
gives it the function table that FMPy's FMU2Slave would give, loaded the same way (``CDLL``
from the binary's own folder), without importing FMPy, whose package imports numpy: about
half of a short run's start (docs/cosimulation.md, "Start-up"). FMPy's native logger proxy
(which formats the FMU's printf-style messages) is loaded from FMPy's package folder, found
without importing the package.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
from ctypes import POINTER, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

fmi2Component = c_void_p
fmi2CallbackLoggerTYPE = ctypes.CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
fmi2CallbackAllocateMemoryTYPE = ctypes.CFUNCTYPE(c_void_p, c_size_t, c_size_t)
fmi2CallbackFreeMemoryTYPE = ctypes.CFUNCTYPE(None, c_void_p)
fmi2StepFinishedTYPE = ctypes.CFUNCTYPE(None, c_void_p, c_int)


class fmi2CallbackFunctions(ctypes.Structure):  # noqa: N801 (the C type's name)
    """FMI 2.0's fmi2CallbackFunctions (fmi2FunctionTypes.h)."""

    _fields_ = [("logger", fmi2CallbackLoggerTYPE),
                ("allocateMemory", fmi2CallbackAllocateMemoryTYPE),
                ("freeMemory", fmi2CallbackFreeMemoryTYPE),
                ("stepFinished", fmi2StepFinishedTYPE),
                ("componentEnvironment", c_void_p)]


_C = c_void_p
#: name -> (result type, argument types) of the functions the master calls (fmi2Functions.h)
SIGNATURES: dict[str, tuple[object, list[object]]] = {
    "fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p,
                                   POINTER(fmi2CallbackFunctions), c_int, c_int]),
    "fmi2SetupExperiment": (c_int, [_C, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [_C]),
    "fmi2ExitInitializationMode": (c_int, [_C]),
    "fmi2Terminate": (c_int, [_C]),
    "fmi2Reset": (c_int, [_C]),
    "fmi2FreeInstance": (None, [_C]),
    "fmi2SetReal": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_double)]),
    "fmi2GetReal": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_double)]),
    "fmi2SetInteger": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2GetInteger": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetBoolean": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2GetBoolean": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_int)]),
    "fmi2SetString": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_char_p)]),
    "fmi2DoStep": (c_int, [_C, c_double, c_double, c_int]),
    "fmi2GetFMUstate": (c_int, [_C, POINTER(c_void_p)]),
    "fmi2SetFMUstate": (c_int, [_C, c_void_p]),
    "fmi2FreeFMUstate": (c_int, [_C, POINTER(c_void_p)]),
    "fmi2SerializedFMUstateSize": (c_int, [_C, c_void_p, POINTER(c_size_t)]),
    "fmi2SerializeFMUstate": (c_int, [_C, c_void_p, POINTER(c_char), c_size_t]),
    "fmi2DeSerializeFMUstate": (c_int, [_C, POINTER(c_char), c_size_t, POINTER(c_void_p)]),
    "fmi2SetRealInputDerivatives": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_int),
                                            POINTER(c_double)]),
    "fmi2GetRealOutputDerivatives": (c_int, [_C, POINTER(c_uint), c_size_t, POINTER(c_int),
                                             POINTER(c_double)]),
}
_B = ctypes.c_bool
_PB, _PD, _VR3 = POINTER(ctypes.c_bool), POINTER(c_double), POINTER(ctypes.c_uint32)
#: The same for FMI 3.0's co-simulation (fmi3Functions.h; every value call takes nValues)
SIGNATURES3: dict[str, tuple[object, list[object]]] = {
    "fmi3InstantiateCoSimulation": (c_void_p, [c_char_p, c_char_p, c_char_p, _B, _B, _B, _B,
                                               _VR3, c_size_t, c_void_p, c_void_p, c_void_p]),
    "fmi3EnterInitializationMode": (c_int, [_C, _B, c_double, c_double, _B, c_double]),
    "fmi3ExitInitializationMode": (c_int, [_C]),
    "fmi3Terminate": (c_int, [_C]),
    "fmi3Reset": (c_int, [_C]),
    "fmi3FreeInstance": (None, [_C]),
    "fmi3SetFloat64": (c_int, [_C, _VR3, c_size_t, _PD, c_size_t]),
    "fmi3GetFloat64": (c_int, [_C, _VR3, c_size_t, _PD, c_size_t]),
    "fmi3SetInt32": (c_int, [_C, _VR3, c_size_t, POINTER(ctypes.c_int32), c_size_t]),
    "fmi3SetInt64": (c_int, [_C, _VR3, c_size_t, POINTER(ctypes.c_int64), c_size_t]),
    "fmi3SetBoolean": (c_int, [_C, _VR3, c_size_t, _PB, c_size_t]),
    "fmi3SetString": (c_int, [_C, _VR3, c_size_t, POINTER(c_char_p), c_size_t]),
    "fmi3DoStep": (c_int, [_C, c_double, c_double, _B, _PB, _PB, _PB, _PD]),
    "fmi3GetFMUState": (c_int, [_C, POINTER(c_void_p)]),
    "fmi3SetFMUState": (c_int, [_C, c_void_p]),
    "fmi3FreeFMUState": (c_int, [_C, POINTER(c_void_p)]),
    "fmi3SerializedFMUStateSize": (c_int, [_C, c_void_p, POINTER(c_size_t)]),
    "fmi3SerializeFMUState": (c_int, [_C, c_void_p, POINTER(c_char), c_size_t]),
}
PLATFORM = {"linux": ("linux64", ".so"), "darwin": ("darwin64", ".dylib"),
            "win32": ("win64", ".dll")}
#: FMI 3.0's platform tuples (section 2.5.1.2)
PLATFORM3 = {"linux": "x86_64-linux", "darwin": "x86_64-darwin", "win32": "x86_64-windows"}


def binary_path(unzip_dir: str | Path, model_identifier: str, fmi_version: str = "2.0") -> Path:
    """The FMU's shared library for this platform (FMI 2.0, section 2.4: binaries/<platform>;
    FMI 3.0: binaries/<platform tuple>)."""
    folder, suffix = PLATFORM.get(sys.platform, PLATFORM["linux"])
    if fmi_version.startswith("3."):
        folder = PLATFORM3.get(sys.platform, PLATFORM3["linux"])
    return Path(unzip_dir, "binaries", folder, model_identifier + suffix)


def load_functions(unzip_dir: str | Path, model_identifier: str,
                   fmi_version: str = "2.0") -> dict[str, object]:
    """The FMI functions of an extracted FMU, name -> ctypes function with its signature
    (functions the binary lacks are left out); OSError if the binary cannot be loaded."""
    path = binary_path(unzip_dir, model_identifier, fmi_version)
    if not path.is_file():
        raise OSError(f"Cannot find shared library {path}.")
    work_dir = os.getcwd()
    os.chdir(path.parent)  # as FMPy: some binaries resolve their dependencies from there
    try:
        library = ctypes.CDLL(str(path))
    finally:
        os.chdir(work_dir)
    functions = {}
    signatures = SIGNATURES3 if fmi_version.startswith("3.") else SIGNATURES
    for name, (result, arguments) in signatures.items():
        function = getattr(library, name, None)
        if function is not None:
            function.restype, function.argtypes = result, arguments
            functions[name] = function
    functions["library"] = library  # kept alive with the table
    return functions


def logger_proxy():
    """FMPy's ``addLoggerProxy`` (a native function that formats an FMU's variadic log
    message before calling the Python logger), loaded from FMPy's package folder without
    importing FMPy; None where it is missing."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    folder, suffix = PLATFORM.get(sys.platform, PLATFORM["linux"])
    path = Path(next(iter(spec.submodule_search_locations)), "logging", folder, "logging" + suffix)
    try:
        function = ctypes.CDLL(str(path)).addLoggerProxy
    except (OSError, AttributeError):
        return None
    function.argtypes, function.restype = [c_void_p], None
    return function
