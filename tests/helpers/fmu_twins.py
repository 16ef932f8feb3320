"""Run one FMI call sequence on an FMU through FMPy's FMU2Slave, in a child process, and
report what a host sees: each call's status, the log lines it caused and the values it read.

Used by tests/fmus/test_fmu_twins.py to hold the pythonfmu and the native build of every FMU to
each other (docs/hosting.md#misuse-and-errors). The child process keeps a crash (a state
given to the wrong FMU, a use after free) from taking the test run with it: its exit status
is part of the report.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

#: The scenarios, as Python run in the child with ``fmu`` (an FMU2Slave, instantiated with
#: logging on), ``other`` (a second instance, of the other FMU of the pair), ``vr`` (value
#: references by name), ``call(label, function, *args)`` and ``md`` in scope.
SCENARIOS: dict[str, str] = {
    # A state taken after a few steps and restored into a fresh instance (as the Reference
    # FMUs' fmusim does with --initial-fmu-state-file): the fresh instance continues from it.
    "state into a fresh instance": """
start(fmu)
for k in range(3):
    call(f"doStep {k}", fmu.doStep, k * 1e-3, 1e-3)
state = call("getFMUstate", fmu.getFMUstate)
data = call("serializeFMUstate", fmu.serializeFMUstate, state)
fresh = instance("fresh")
call("setFMUstate into a fresh instance", fresh.setFMUstate, state)
call("doStep of the fresh instance", fresh.doStep, 3e-3, 1e-3)
read(fresh, "fresh")
third = instance("third")
call("setFMUstate of a deserialised state", third.setFMUstate,
     third.deSerializeFMUstate(data))
call("doStep after a deserialised state", third.doStep, 3e-3, 1e-3)
read(third, "third")
call("doStep of the original", fmu.doStep, 3e-3, 1e-3)
read(fmu, "original")
""",
    # Misuse of states: another FMU's, NULL, into another's; a freed one and freed twice on
    # the native build only (pythonfmu's binary hands the glue the released Python object, a
    # use after free inside the interpreter that happens to be refused: not a promise).
    "wrong and freed states": """
start(fmu)
start(other)
foreign = other.getFMUstate()
call("setFMUstate with another FMU's state", fmu.setFMUstate, foreign)
call("getFMUstate into another FMU's state", fmu.fmi2GetFMUstate, fmu.component,
     byref(foreign))
call("another FMU's state still its own", other.setFMUstate, foreign)
own = fmu.getFMUstate()
call("freeFMUstate", fmu.fmi2FreeFMUstate, fmu.component, byref(c_void_p(own.value)))
if not md.coSimulation.needsExecutionTool:  # pythonfmu would use a released Python object
    call("setFMUstate with a freed state", fmu.setFMUstate, own)
    call("freeFMUstate again", fmu.fmi2FreeFMUstate, fmu.component, byref(c_void_p(own.value)))
size = c_size_t()
call("serializedFMUstateSize of NULL", fmu.fmi2SerializedFMUstateSize, fmu.component, None,
     byref(size))
call("serializeFMUstate of NULL", fmu.fmi2SerializeFMUstate, fmu.component, None,
     create_string_buffer(64), 64)
call("setFMUstate of NULL", fmu.fmi2SetFMUstate, fmu.component, None)
call("doStep after all that", fmu.doStep, 0.0, 1e-3)
read(fmu, "after")
""",
    # Call orders FMI 2.0 does not allow, and setters with a bad reference among good ones.
    "call order and setters": """
call("setupExperiment", fmu.setupExperiment, None, 0.0)
call("enterInitializationMode", fmu.enterInitializationMode)
call("enterInitializationMode again", fmu.enterInitializationMode)
call("setupExperiment in initialisation mode", fmu.setupExperiment, None, 5.0)
first = md.modelVariables[0]
call("setReal of a good and a bad reference", fmu.setReal, [vr[REAL_INPUT], 99999], [0.25, 1.0])
call("getReal of the good one", fmu.getReal, [vr[REAL_INPUT]])
call("setInteger of a good and a bad reference", fmu.setInteger,
     [vr[INTEGER_PARAMETER], 99999], [3, 1]) if INTEGER_PARAMETER else None
call("getInteger of the good one", fmu.getInteger,
     [vr[INTEGER_PARAMETER]]) if INTEGER_PARAMETER else None
call("getString", fmu.getString, [0])
call("exitInitializationMode", fmu.exitInitializationMode)
call("exitInitializationMode again", fmu.exitInitializationMode)
call("doStep at another time", fmu.doStep, 5.0, 1e-3)
call("doStep", fmu.doStep, 0.0, 1e-3)
call("setDebugLogging with other categories", fmu.setDebugLogging, True, ["logAll"])
call("doStep at another time, not logged", fmu.doStep, 5.0, 1e-3)
call("setDebugLogging with logStatusError", fmu.setDebugLogging, True, ["logStatusError"])
call("doStep at another time, logged", fmu.doStep, 5.0, 1e-3)
call("setDebugLogging off", fmu.setDebugLogging, False, [])
call("doStep at another time, logging off", fmu.doStep, 5.0, 1e-3)
call("setDebugLogging on", fmu.setDebugLogging, True, [])
call("terminate", fmu.terminate)
call("doStep after terminate", fmu.doStep, 1e-3, 1e-3)
call("reset", fmu.reset)
start(fmu)
call("doStep after reset", fmu.doStep, 0.0, 1e-3)
read(fmu, "after reset")
""",
    # A step that fails half-way (the plant's state overflows): later steps are refused
    # until a state is restored, then the instance steps as if it never failed.
    "a failed step": """
start(fmu)
call("doStep", fmu.doStep, 0.0, 1e-3)
state = call("getFMUstate", fmu.getFMUstate)
call("setReal tau_ext = 1e308", fmu.setReal, [vr["tau_ext"]], [1e308])
call("doStep that overflows", fmu.doStep, 1e-3, 1e-3)
call("doStep after the failure", fmu.doStep, 1e-3, 1e-3)
call("setFMUstate", fmu.setFMUstate, state)
call("doStep after restoring", fmu.doStep, 1e-3, 1e-3)
read(fmu, "restored")
""",
    # fmi2Instantiate with a GUID that is not the modelDescription's (NULL and one line), a
    # second fmi2FreeInstance of an instance, and fmi2FreeInstance(NULL), as a host calls it
    # after a failed fmi2Instantiate: each told on standard error and ignored.
    "GUID and free": """
call("instantiate with another GUID", instantiated, b"{not-this-fmu}")
c = call("instantiate with no GUID", instantiated, None)
call("freeInstance of that one", fmu.fmi2FreeInstance, c)
c = call("instantiate with the GUID", instantiated, md.guid.encode())
call("freeInstance", fmu.fmi2FreeInstance, c)
call("freeInstance again", fmu.fmi2FreeInstance, c)
call("freeInstance of NULL", fmu.fmi2FreeInstance, None)
""",
    # fmi2Instantiate as Model Exchange, of an FMU that has co-simulation only.
    "co-simulation only": """
c = call("instantiate as model exchange", instantiated, md.guid.encode(), 0)
call("freeInstance of NULL", fmu.fmi2FreeInstance, c)
""",
}

_CHILD = """
import json, sys
from pathlib import Path
from ctypes import byref, c_size_t, c_void_p, create_string_buffer
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, calloc, free)

jobs = json.loads(sys.argv[1])
reports, report, lines = {}, [], []

def log(env, name, status, category, message):
    lines.append([status, category.decode() if category else None, message.decode()])

callbacks = fmi2CallbackFunctions(logger=fmi2CallbackLoggerTYPE(log),
                                  allocateMemory=fmi2CallbackAllocateMemoryTYPE(calloc),
                                  freeMemory=fmi2CallbackFreeMemoryTYPE(free))

def instance(name, fmu_path=None):
    fmu_path = fmu_path or path
    md = read_model_description(fmu_path)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate(callbacks=callbacks, loggingOn=True)
    return slave

def call(label, function, *args):
    del lines[:]
    try:
        result, status = function(*args), 0
    except FMICallException as error:
        result, status = None, error.status
    if isinstance(result, int) and not isinstance(result, bool) and label.startswith("fmi2"):
        status, result = result, None
    shown = list(result) if isinstance(result, list) else result
    if label.startswith(("getFMUstate", "serializeFMUstate")):
        shown = None  # addresses and bytes differ between the builds
    if label.startswith("instantiate"):
        shown = "instance" if result else "NULL"
    report.append([label, status, shown, list(lines)])
    return result

def instantiated(guid, kind=1):  # fmi2Instantiate (1 co-simulation, 0 model exchange), logging on
    component = fmu.fmi2Instantiate(b"probe", kind, guid,
                                    Path(fmu.unzipDirectory, "resources").as_uri().encode(),
                                    byref(callbacks), 0, 1)
    return component

def start(slave):
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()

def read(slave, label):
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    call(f"outputs of {label}", slave.getReal, [vr[n] for n in names])

try:
    for path, other_path, scenarios in jobs:
        md = read_model_description(path)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        REAL_INPUT = next(v.name for v in md.modelVariables
                          if v.causality in ("input", "parameter") and v.type == "Real")
        INTEGER_PARAMETER = next((v.name for v in md.modelVariables if v.causality == "parameter"
                                  and v.type in ("Integer", "Enumeration")), None)
        reports[path] = {}
        for name, code in scenarios.items():
            reports[path][name] = report = []
            fmu = instance("twin")
            other = instance("other", other_path)
            exec(code)
finally:
    print(json.dumps(reports))
"""


def run_scenarios(jobs: list[tuple[Path, Path, list[str]]]) -> dict:
    """For each job (an FMU, an FMU of another model, scenario names), run ``SCENARIOS[name]``
    for each name on fresh instances, all in one child process: {"exit": its exit status,
    "stderr": its standard error, "calls": {FMU path: {name: [[label, status, values, log
    lines] per call]}}}."""
    payload = [[str(fmu), str(other), {name: SCENARIOS[name] for name in names}]
               for fmu, other, names in jobs]
    done = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(payload)],
                          capture_output=True, text=True, timeout=300)
    lines = done.stdout.strip().splitlines()
    return {"exit": done.returncode, "calls": json.loads(lines[-1]) if lines else {},
            "stderr": done.stderr}


if __name__ == "__main__":  # print the reports: fmu_twins.py FMU OTHER SCENARIO...
    print(json.dumps(run_scenarios([(Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:])]),
                     indent=1))
