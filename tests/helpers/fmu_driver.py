"""A minimal, explicit FMPy loop for tests: instantiate, initialise, step with held inputs.

The master algorithm proper lives in orchestrator/ (a later layer); the FMU tests drive the
FMUs directly through FMPy's FMU2Slave so that what they check is the FMU alone.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


class DrivenFmu:
    """One FMU instance driven by hand, with variables addressed by name."""

    def __init__(self, fmu_path: Path, instance_name: str = "instance", start_values=None,
                 unzip_dir: str | None = None, start_time: float = 0.0,
                 logging_on: bool = False) -> None:
        self.md = read_model_description(str(fmu_path))
        self.unzip_dir = unzip_dir or extract(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(loggingOn=logging_on)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for name, value in (start_values or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()
        self.time = start_time

    def set(self, name: str, value) -> None:
        if self.types[name] in ("Integer", "Enumeration"):
            self.fmu.setInteger([self.vr[name]], [int(value)])
        elif self.types[name] == "Boolean":
            self.fmu.setBoolean([self.vr[name]], [bool(value)])
        else:
            self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, name: str) -> float:
        if self.types[name] in ("Integer", "Enumeration"):
            return self.fmu.getInteger([self.vr[name]])[0]
        if self.types[name] == "Boolean":
            return self.fmu.getBoolean([self.vr[name]])[0]
        return self.fmu.getReal([self.vr[name]])[0]

    def get_many(self, names) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def serialized_state(self) -> dict:
        """The FMU's serialised state, decoded (pythonfmu serialises it as JSON)."""
        state = self.fmu.getFMUstate()
        raw = self.fmu.serializeFMUstate(state)
        self.fmu.freeFMUstate(state)
        return json.loads(bytes(raw).decode("utf-8"))

    def close(self) -> None:
        """Terminate and free the instance (FMPy also unloads the binary)."""
        self.fmu.terminate()
        self.fmu.freeInstance()


_FAILING_RUN = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from fmu_driver import DrivenFmu
    from fmpy.fmi1 import FMICallException
    name, value, mode, logging_on = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
    try:
        if mode == "parameter":
            DrivenFmu({fmu!r}, start_values={{name: value}}, logging_on=logging_on)
        else:
            driven = DrivenFmu({fmu!r}, logging_on=logging_on)
            driven.step(0.0, 0.001)
            driven.set(name, value)
            driven.step(0.001, 0.001)
        print("NO ERROR")
    except FMICallException as error:
        print("FMI ERROR", error)
""")


_MISUSE_RUN = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from fmu_driver import DrivenFmu
    from fmpy.fmi1 import FMICallException
    driven = DrivenFmu({fmu!r}, start_time={start_time!r}, logging_on=True)
    driven.step(driven.time, 0.001)
    try:
        {misuse}
        print("NO ERROR")
    except FMICallException as error:
        print("FMI ERROR", error)
    {after}
""")


def run_misuse_in_subprocess(fmu_path: Path, misuse: str, after: str = "pass",
                             start_time: float = 0.0) -> subprocess.CompletedProcess:
    """In a fresh Python process: initialise the FMU at ``start_time``, take one 1 ms step,
    then run the one-line ``misuse`` on ``driven`` (a DrivenFmu) and print "FMI ERROR
    <exception>" or "NO ERROR"; ``after`` runs next (one line, e.g. a read-back printed)."""
    script = _MISUSE_RUN.format(tests=str(Path(__file__).parent), fmu=str(fmu_path),
                                misuse=misuse, after=after, start_time=start_time)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)


def run_failing_in_subprocess(fmu_path: Path, name: str, value: float, mode: str,
                              logging_on: bool) -> subprocess.CompletedProcess:
    """Set a bad parameter (mode "parameter") or a bad input at t = 1 ms (mode "input") in a
    fresh Python process and report what happened: "FMI ERROR <exception>" or "NO ERROR" on
    stdout, the FMU's messages on stdout (FMI log) and stderr. A crash shows as a non-zero
    return code."""
    script = _FAILING_RUN.format(tests=str(Path(__file__).parent), fmu=str(fmu_path))
    return subprocess.run([sys.executable, "-c", script, name, repr(value), mode, str(int(logging_on))],
                          capture_output=True, text=True, timeout=120)
