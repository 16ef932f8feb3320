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
}
PLATFORM = {"linux": ("linux64", ".so"), "darwin": ("darwin64", ".dylib"),
            "win32": ("win64", ".dll")}


def binary_path(unzip_dir: str | Path, model_identifier: str) -> Path:
    """The FMU's shared library for this platform (FMI 2.0, section 2.4: binaries/<platform>)."""
    folder, suffix = PLATFORM.get(sys.platform, PLATFORM["linux"])
    return Path(unzip_dir, "binaries", folder, model_identifier + suffix)


def load_functions(unzip_dir: str | Path, model_identifier: str) -> dict[str, object]:
    """The FMI functions of an extracted FMU, name -> ctypes function with its signature
    (functions the binary lacks are left out); OSError if the binary cannot be loaded."""
    path = binary_path(unzip_dir, model_identifier)
    if not path.is_file():
        raise OSError(f"Cannot find shared library {path}.")
    work_dir = os.getcwd()
    os.chdir(path.parent)  # as FMPy: some binaries resolve their dependencies from there
    try:
        library = ctypes.CDLL(str(path))
    finally:
        os.chdir(work_dir)
    functions = {}
    for name, (result, arguments) in SIGNATURES.items():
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
