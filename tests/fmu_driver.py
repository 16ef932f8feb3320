"""A minimal, explicit FMPy loop for tests: instantiate, initialise, step with held inputs.

The master algorithm proper lives in orchestrator/ (a later layer); the FMU tests drive the
FMUs directly through FMPy's FMU2Slave so that what they check is the FMU alone.
"""

from __future__ import annotations

import json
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
        if self.types[name] == "Integer":
            self.fmu.setInteger([self.vr[name]], [int(value)])
        else:
            self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, name: str) -> float:
        if self.types[name] == "Integer":
            return self.fmu.getInteger([self.vr[name]])[0]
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
        """Terminate and free the instance (the binary stays loaded: see fmu_glue.pin_own_binary)."""
        self.fmu.terminate()
        self.fmu.freeInstance()
