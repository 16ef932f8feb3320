"""Misuse a host may commit against the native FMUs: NULL arrays, NaN inputs to Model Exchange,
and where the FMUs' messages go (docs/hosting.md#misuse-and-errors).

Each case runs the real built binary through ctypes in a child process (a segfault there is
an exit status, not a lost test run) and reports each call's status, the lines the FMU gave
the host's logger and what it wrote to standard error. The references: FMI's statuses (an
error is fmi2Error/fmi3Error = 3), the co-simulation step's refusal of a NaN input (the same
words), and FMI's rule that an FMU reports through the logger callback the host gave.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ERROR = 3

_PRELUDE = textwrap.dedent("""
    import ctypes, json, math, sys
    from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p, cast
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, calloc, free)
    path, use_logger = sys.argv[1], sys.argv[2] == "1"
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nx = len(md.derivatives)
    lines, report = [], []
    def log2(env, name, status, category, message):
        lines.append(message.decode())
    def log3(env, status, category, message):
        lines.append(message.decode())
    def call(label, function, *args):
        del lines[:]
        status = function(*args)
        sys.stderr.flush()
        report.append([label, status, list(lines)])
    NULL = None
    doubles = lambda n: (c_double * n)()
    refs = lambda *names: (c_uint * len(names))(*[vr[n] for n in names])
""")

FMI2 = _PRELUDE + textwrap.dedent("""
    dll = ctypes.CDLL(str(next(__import__("pathlib").Path(extract(path)).glob("binaries/*/*.so"))))
    callbacks = fmi2CallbackFunctions(
        logger=fmi2CallbackLoggerTYPE(log2) if use_logger else fmi2CallbackLoggerTYPE(),
        allocateMemory=fmi2CallbackAllocateMemoryTYPE(calloc),
        freeMemory=fmi2CallbackFreeMemoryTYPE(free))
    for f in ("fmi2Instantiate",):
        getattr(dll, f).restype = c_void_p
    def instance(kind):
        dll.fmi2Instantiate.argtypes = [ctypes.c_char_p, c_int, ctypes.c_char_p, ctypes.c_char_p,
                                        c_void_p, c_int, c_int]
        c = c_void_p(dll.fmi2Instantiate(b"probe", kind, md.guid.encode(), b"file:///tmp",
                                         ctypes.addressof(callbacks), 0, 1))
        dll.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
        dll.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
        dll.fmi2EnterInitializationMode(c)
        dll.fmi2ExitInitializationMode(c)
        return c
    scenario = sys.argv[3]
    if scenario == "null":
        cs = instance(1)
        call("fmi2GetReal NULL vr", dll.fmi2GetReal, cs, NULL, c_size_t(1), doubles(1))
        call("fmi2GetReal NULL values", dll.fmi2GetReal, cs, refs("theta"), c_size_t(1), NULL)
        call("fmi2GetReal NULL, 0 values", dll.fmi2GetReal, cs, NULL, c_size_t(0), NULL)
        call("fmi2SetReal NULL values", dll.fmi2SetReal, cs, refs("tau"), c_size_t(1), NULL)
        call("fmi2GetInteger NULL values", dll.fmi2GetInteger, cs, refs("n_modes"), c_size_t(1), NULL)
        call("fmi2SetInteger NULL vr", dll.fmi2SetInteger, cs, NULL, c_size_t(1), (c_int * 1)(2))
        call("fmi2GetString NULL vr", dll.fmi2GetString, cs, NULL, c_size_t(1), (c_void_p * 1)())
        call("fmi2GetRealStatus NULL", dll.fmi2GetRealStatus, cs, c_int(2), NULL)
        me = instance(0)
        call("fmi2GetDerivatives NULL", dll.fmi2GetDerivatives, me, NULL, c_size_t(nx))
        call("fmi2GetContinuousStates NULL", dll.fmi2GetContinuousStates, me, NULL, c_size_t(nx))
        call("fmi2SetContinuousStates NULL", dll.fmi2SetContinuousStates, me, NULL, c_size_t(nx))
        call("fmi2GetNominalsOfContinuousStates NULL", dll.fmi2GetNominalsOfContinuousStates, me,
             NULL, c_size_t(nx))
        call("fmi2GetDerivatives after all that", dll.fmi2GetDerivatives, me, doubles(nx),
             c_size_t(nx))
    elif scenario == "nan":
        dll.fmi2SetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
        for name in ("tau", "tau_ext"):
            me = instance(0)
            call(f"fmi2SetReal {name} = nan", dll.fmi2SetReal, me, refs(name), 1,
                 (c_double * 1)(math.nan))
            call(f"fmi2GetDerivatives {name}", dll.fmi2GetDerivatives, me, doubles(nx), c_size_t(nx))
            call(f"fmi2GetReal {name}", dll.fmi2GetReal, me, refs("theta"), c_size_t(1), doubles(1))
            call(f"fmi2GetDerivatives {name} again", dll.fmi2GetDerivatives, me, doubles(nx),
                 c_size_t(nx))
            call(f"fmi2SetReal {name} = 1", dll.fmi2SetReal, me, refs(name), 1, (c_double * 1)(1.0))
            call(f"fmi2GetDerivatives {name} of a finite input", dll.fmi2GetDerivatives, me, doubles(nx),
                 c_size_t(nx))
    elif scenario == "refusal":
        cs = instance(1)
        call("fmi2GetReal of a bad reference", dll.fmi2GetReal, cs, (c_uint * 1)(99999),
             c_size_t(1), doubles(1))
    print(json.dumps(report))
""")

FMI3 = _PRELUDE + textwrap.dedent("""
    from fmpy.fmi3 import fmi3LogMessageCallback
    dll = ctypes.CDLL(str(next(__import__("pathlib").Path(extract(path)).glob("binaries/*/*.so"))))
    logger = fmi3LogMessageCallback(log3)
    dll.fmi3InstantiateModelExchange.restype = c_void_p
    dll.fmi3InstantiateModelExchange.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                                 c_bool, c_bool, c_void_p, c_void_p]
    dll.fmi3InstantiateCoSimulation.restype = c_void_p
    dll.fmi3InstantiateCoSimulation.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                                c_bool, c_bool, c_bool, c_bool, c_void_p, c_size_t,
                                                c_void_p, c_void_p, c_void_p]
    dll.fmi3EnterInitializationMode.argtypes = [c_void_p, c_bool, c_double, c_double, c_bool,
                                                c_double]
    log = cast(logger, c_void_p) if use_logger else None
    def started(c):
        c = c_void_p(c)
        dll.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
        dll.fmi3ExitInitializationMode(c)
        return c
    def me_instance():
        return started(dll.fmi3InstantiateModelExchange(b"probe", md.guid.encode(), b"/tmp/",
                                                        False, True, None, log))
    scenario = sys.argv[3]
    if scenario == "null":
        cs = started(dll.fmi3InstantiateCoSimulation(b"probe", md.guid.encode(), b"/tmp/", False,
                                                     True, False, False, None, 0, None, log, None))
        call("fmi3GetFloat64 NULL vr", dll.fmi3GetFloat64, cs, NULL, c_size_t(1), doubles(1),
             c_size_t(1))
        call("fmi3GetFloat64 NULL values", dll.fmi3GetFloat64, cs, refs("theta"), c_size_t(1),
             NULL, c_size_t(1))
        call("fmi3GetFloat64 NULL, 0 values", dll.fmi3GetFloat64, cs, NULL, c_size_t(0), NULL,
             c_size_t(0))
        call("fmi3SetFloat64 NULL values", dll.fmi3SetFloat64, cs, refs("tau"), c_size_t(1), NULL,
             c_size_t(1))
        call("fmi3GetInt32 NULL values", dll.fmi3GetInt32, cs, refs("n_modes"), c_size_t(1), NULL,
             c_size_t(1))
        me = me_instance()
        call("fmi3GetContinuousStateDerivatives NULL", dll.fmi3GetContinuousStateDerivatives, me,
             NULL, c_size_t(nx))
        call("fmi3GetContinuousStates NULL", dll.fmi3GetContinuousStates, me, NULL, c_size_t(nx))
        call("fmi3SetContinuousStates NULL", dll.fmi3SetContinuousStates, me, NULL, c_size_t(nx))
        call("fmi3GetNominalsOfContinuousStates NULL", dll.fmi3GetNominalsOfContinuousStates, me,
             NULL, c_size_t(nx))
        call("fmi3GetContinuousStateDerivatives after all that",
             dll.fmi3GetContinuousStateDerivatives, me, doubles(nx), c_size_t(nx))
    elif scenario == "nan":
        dll.fmi3SetFloat64.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double),
                                       c_size_t]
        for name in ("tau", "tau_ext"):
            me = me_instance()
            call(f"fmi3SetFloat64 {name} = nan", dll.fmi3SetFloat64, me, refs(name), 1,
                 (c_double * 1)(math.nan), 1)
            call(f"fmi3GetContinuousStateDerivatives {name}", dll.fmi3GetContinuousStateDerivatives, me,
                 doubles(nx), c_size_t(nx))
            call(f"fmi3GetFloat64 {name}", dll.fmi3GetFloat64, me, refs("theta"), c_size_t(1),
                 doubles(1), c_size_t(1))
            call(f"fmi3GetContinuousStateDerivatives {name} again", dll.fmi3GetContinuousStateDerivatives,
                 me, doubles(nx), c_size_t(nx))
            call(f"fmi3SetFloat64 {name} = 1", dll.fmi3SetFloat64, me, refs(name), 1,
                 (c_double * 1)(1.0), 1)
            call(f"fmi3GetContinuousStateDerivatives {name} of a finite input",
                 dll.fmi3GetContinuousStateDerivatives, me, doubles(nx), c_size_t(nx))
    print(json.dumps(report))
""")


def _child(script: str, fmu: Path, scenario: str, logger: bool = True
           ) -> tuple[dict[str, tuple[int, list[str]]], str]:
    """Each call's (status, logged lines) by label, and the child's standard error."""
    done = subprocess.run([sys.executable, "-c", script, str(fmu), "1" if logger else "0",
                           scenario], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    return {label: (status, lines) for label, status, lines in json.loads(done.stdout)}, done.stderr


@pytest.fixture(scope="module")
def plants(built: Path) -> dict[str, Path]:
    """The native plant of each FMI version (both have Model Exchange), or a skip."""
    fmi2 = built / "fmus" / "native" / "FlexibleLinkPlant.fmu"
    fmi3 = built / "fmus" / "native" / "fmi3" / "FlexibleLinkPlant.fmu"
    if not (fmi2.is_file() and fmi3.is_file()):
        pytest.skip("no native FMUs: the build found no C compiler")
    return {"2.0": fmi2, "3.0": fmi3}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_null_arrays_are_refused_with_one_line(plants: dict[str, Path], version: str) -> None:
    """Every getter and ME call given NULL for an array it must read or write: an error and one
    line, the instance goes on. NULL with a count of 0 is accepted (nothing is read)."""
    calls, stderr = _child(FMI2 if version == "2.0" else FMI3, plants[version], "null")
    for label, (status, lines) in calls.items():
        if "after all that" in label or ", 0 values" in label:
            assert (status, lines) == (0, []), label
        else:
            call = label.split()[0]
            assert status == ERROR and len(lines) == 1, (label, status, lines)
            assert lines[0].startswith(f"FlexibleLinkPlant 'probe': {call}: no array given (NULL) "
                                       "for "), lines[0]
    assert stderr == ""  # the host gave a logger: the lines went there only


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_model_exchange_refuses_derivatives_of_a_nan_input(plants: dict[str, Path],
                                                           version: str) -> None:
    """A NaN tau or tau_ext: the derivatives are refused (one line, as the co-simulation step
    says it) until the input is finite again, also after a getter refreshed the outputs; the
    setter and the getters take it, as in co-simulation (where the step refuses it)."""
    calls, _ = _child(FMI2 if version == "2.0" else FMI3, plants[version], "nan")
    prefix = "fmi2" if version == "2.0" else "fmi3"
    derivatives = f"{prefix}GetDerivatives" if version == "2.0" \
        else f"{prefix}GetContinuousStateDerivatives"
    setter = f"{prefix}SetReal" if version == "2.0" else f"{prefix}SetFloat64"
    getter = f"{prefix}GetReal" if version == "2.0" else f"{prefix}GetFloat64"
    assert len(calls) == 12
    for name in ("tau", "tau_ext"):
        assert calls[f"{setter} {name} = nan"] == (0, [])
        assert calls[f"{getter} {name}"] == (0, [])  # outputs refreshed: still refused below
        line = (f"FlexibleLinkPlant 'probe': {derivatives}: input {name} = nan is not finite at "
                "t = 0.0 s")
        assert calls[f"{derivatives} {name}"] == (ERROR, [line])
        assert calls[f"{derivatives} {name} again"] == (ERROR, [line])
        assert calls[f"{derivatives} {name} of a finite input"] == (0, [])

def test_messages_go_to_the_logger_given_else_to_standard_error(plants: dict[str, Path]) -> None:
    """FMI: an FMU reports through the host's logger. With one (and logging on), the native
    FMU writes nothing to standard error; with none, the line goes there (not lost)."""
    calls, stderr = _child(FMI2, plants["2.0"], "refusal", logger=True)
    status, lines = calls["fmi2GetReal of a bad reference"]
    assert status == ERROR and len(lines) == 1 and stderr == ""
    calls, stderr = _child(FMI2, plants["2.0"], "refusal", logger=False)
    assert calls["fmi2GetReal of a bad reference"] == (ERROR, [])
    assert stderr.splitlines() == lines
