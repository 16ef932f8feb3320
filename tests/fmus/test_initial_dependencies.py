"""The InitialUnknowns' dependencies every FMU declares (docs/hosting.md#what-the-fmus-declare).

References: (1) FMI 2.0's rule for ModelStructure/InitialUnknowns (the knowns in
initialisation mode are the inputs, the variables with initial="exact" and the independent
variable, which only the FMI 3.0 builds declare; dependenciesKind "dependent" or "constant"),
checked on every built FMU (pythonfmu, native, FMI 3.0); (2) the FMUs themselves, measured
in initialisation mode through FMPy: an input an initial unknown is declared not to depend
on leaves it bit for bit where it was, so a host that trusts the declaration (OMSimulator,
which builds its initial algebraic loops from it) finds no loop that is not there.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

MODELS = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator", "SensorModel")
FOLDERS = {"pythonfmu": "fmus", "native": "fmus/native", "fmi3": "fmus/native/fmi3"}

#: The initial unknowns that must not depend on any input: the plant's state outputs start
#: from its parameters (theta0, dtheta0, undeflected), g0 is a function of parameters, the
#: reference's outputs of the time.
NO_INPUT = {
    "FlexibleLinkPlant": {"theta", "dtheta", "tip_deflection", "tip_angle", "energy",
                          "power_dissipated", "g0"},
    "ReferenceGenerator": {"r", "dr", "ddr"},
}


def _description(built: Path, folder: str, model: str):
    return read_model_description(str(built / FOLDERS[folder] / f"{model}.fmu"))


def _input_dependencies(unknown) -> set[str]:
    return {v.name for v in unknown.dependencies if v.causality == "input"}


@pytest.mark.parametrize("folder", list(FOLDERS))
@pytest.mark.parametrize("model", MODELS)
def test_every_initial_unknown_declares_knowns_only(built: Path, folder: str, model: str) -> None:
    """Each InitialUnknown lists its dependencies, each an input or a variable with
    initial="exact", all "dependent"; its inputs are those its Outputs entry lists."""
    md = _description(built, folder, model)
    direct = {u.variable.name: _input_dependencies(u) for u in md.outputs}
    assert md.initialUnknowns
    for unknown in md.initialUnknowns:
        name = unknown.variable.name
        assert unknown.dependencies is not None, name
        assert unknown.dependenciesKind == ["dependent"] * len(unknown.dependencies), name
        for known in unknown.dependencies:
            assert (known.causality in ("input", "independent") or known.initial == "exact"), \
                (name, known.name)
        if name in direct:
            assert _input_dependencies(unknown) == direct[name], name
        if name in NO_INPUT.get(model, ()):
            assert not _input_dependencies(unknown), name
    parameters = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert all(parameters <= {v.name for v in u.dependencies} for u in md.initialUnknowns)


def _initialising(path: Path) -> tuple[FMU2Slave, dict]:
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="init")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    return fmu, md


@pytest.mark.parametrize("folder", ["pythonfmu", "native"])
@pytest.mark.parametrize("model", MODELS)
def test_an_input_moves_no_initial_unknown_declared_independent_of_it(built: Path, folder: str,
                                                                      model: str) -> None:
    """In initialisation mode, set each input in turn to another value: the initial unknowns
    whose dependencies omit it stay bit for bit; the plant's ddtheta follows tau (so the
    reading is live)."""
    fmu, md = _initialising(built / FOLDERS[folder] / f"{model}.fmu")
    unknowns = [u for u in md.initialUnknowns if u.variable.type == "Real"]
    references = [u.variable.valueReference for u in unknowns]
    moved_by = {}
    for value, known in enumerate((v for v in md.modelVariables if v.causality == "input"), 1):
        before = fmu.getReal(references)
        fmu.setReal([known.valueReference], [0.25 * value])
        after = fmu.getReal(references)
        moved_by[known.name] = {u.variable.name for u, a, b in zip(unknowns, after, before)
                                if a != b}
        for unknown in unknowns:
            if known not in unknown.dependencies:
                assert unknown.variable.name not in moved_by[known.name], (known.name, unknown)
    fmu.exitInitializationMode()
    fmu.terminate()
    fmu.freeInstance()
    if model == "FlexibleLinkPlant":
        assert "ddtheta" in moved_by["tau"]
