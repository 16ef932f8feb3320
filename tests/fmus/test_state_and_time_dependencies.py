"""The Outputs' and Derivatives' dependencies on states and time (docs/hosting.md#what-the-fmus-declare).

References: (1) the standards' ModelStructure rules: in FMI 2.0 the knowns of an Output or
Derivative are the inputs, the continuous states and the independent variable, and a listed
set is complete; FMI 3.0 adds the parameters (a known not listed has a partial derivative
identically zero) and says the independent variable "should be treated as any other
variable when it comes to dependencies"; (2) the plant's equations as
docs/model.md writes them, read here by hand (independent of the build, which traces them):
which state and input enters which output; (3) the FMUs themselves through FMPy: in the ME
plant's continuous-time mode, a state, an input or the time changed moves exactly the outputs
and derivatives declared to depend on it, bit for bit nothing else.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model

from flexcosim.packaging.fmus import BuildError
from flexcosim.packaging.native_me import declare_dependencies, max_modes
from flexcosim.packaging.traced_dependencies import Traced, knowns_of

MODELS = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator", "SensorModel")
FOLDERS = {"pythonfmu": "fmus", "native": "fmus/native", "fmi3": "fmus/native/fmi3"}
N = range(1, max_modes() + 1)
DELTAS = {f"delta_{i}" for i in N}
RATES = {f"delta_dot_{i}" for i in N}
#: Every known of the ME plant but the time: its states and its two inputs.
ALL = {"theta", "dtheta", "tau", "tau_ext"} | DELTAS | RATES

#: The plant's outputs and state derivatives -> the states and inputs they depend on, from
#: docs/model.md: theta'' (and the modal accelerations it is solved with) from the whole state
#: and both torques; tau_total = sat(tau) + tau_ext + M_r*(delta) d(theta, t); the energy
#: without theta; the dissipation from the rates.
PLANT = {
    "theta": {"theta"}, "dtheta": {"dtheta"}, "ddtheta": ALL,
    "tip_deflection": DELTAS, "tip_angle": {"theta"} | DELTAS, "tau_applied": {"tau"},
    "tau_total": {"theta", "tau", "tau_ext"} | DELTAS, "Omega": ALL,
    "energy": {"dtheta"} | DELTAS | RATES, "power_dissipated": {"dtheta"} | RATES,
    **{f"delta_dot_{i}": {f"delta_dot_{i}"} for i in N},
    **{f"delta_ddot_{i}": ALL for i in N},
}

#: The plant's variables that the disturbance d_cos cos(d_omega t) reaches.
PLANT_ON_TIME = {"ddtheta", "tau_total", "Omega"} | {f"delta_ddot_{i}" for i in N}


def _description(built: Path, folder: str, model: str):
    return read_model_description(str(built / FOLDERS[folder] / f"{model}.fmu"))


def _names(unknown) -> set[str]:
    return {v.name for v in unknown.dependencies}


@pytest.mark.parametrize("folder", list(FOLDERS))
@pytest.mark.parametrize("model", MODELS)
def test_outputs_and_derivatives_list_knowns_only(built: Path, folder: str, model: str) -> None:
    """Each Output and Derivative lists its dependencies, each an input, a continuous state
    or (FMI 3.0) a parameter or the independent variable; FMI 3.0 lists every parameter; the
    inputs are the same in every build."""
    md = _description(built, folder, model)
    reference = {u.variable.name: {v.name for v in u.dependencies if v.causality == "input"}
                 for u in _description(built, "pythonfmu", model).outputs}
    states = {d.variable.derivative.name for d in md.derivatives}
    fmi3_knowns = ("parameter", "independent") if folder == "fmi3" else ()
    parameters = {v.name for v in md.modelVariables if v.causality == "parameter"}
    for unknown in [*md.outputs, *md.derivatives]:
        name = unknown.variable.name
        assert unknown.dependencies is not None, name
        assert unknown.dependenciesKind == ["dependent"] * len(unknown.dependencies), name
        for known in unknown.dependencies:
            assert (known.causality == "input" or known.name in states
                    or known.causality in fmi3_knowns), (name, known.name)
        assert (parameters <= _names(unknown)) == (folder == "fmi3"), name
        if unknown in md.outputs:
            inputs = {v.name for v in unknown.dependencies if v.causality == "input"}
            assert inputs == reference[name], name


@pytest.mark.parametrize("folder", ["native", "fmi3"])
def test_the_me_plant_lists_the_states_and_inputs_of_its_equations(built: Path,
                                                                   folder: str) -> None:
    md = _description(built, folder, "FlexibleLinkPlant")
    parameters = {v.name for v in md.modelVariables if v.causality == "parameter"}
    listed = {u.variable.name: _names(u) - {"time"} - parameters
              for u in [*md.outputs, *md.derivatives]}
    assert listed == PLANT


def _time_dependent(md) -> set[str]:
    return {u.variable.name for u in [*md.outputs, *md.derivatives, *md.initialUnknowns]
            if "time" in _names(u)}


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_lists_time_where_the_values_depend_on_it(built: Path, model: str) -> None:
    """The reference's r(t), r'(t), r''(t), every controller output (its transient profile
    reads the time: a superset), the plant's variables the disturbance reaches; no sensor
    output. The FMI 2.0 builds declare no independent variable, so list none."""
    md = _description(built, "fmi3", model)
    expected = {
        "FlexibleLinkPlant": PLANT_ON_TIME,
        "NesoAtsmcController": {u.variable.name for u in md.outputs},
        "ReferenceGenerator": {"r", "dr", "ddr"},
        "SensorModel": set(),
    }[model]
    assert _time_dependent(md) == expected
    assert [v.name for v in md.modelVariables if v.causality == "independent"] == ["time"]
    for folder in ("pythonfmu", "native"):
        assert not [v for v in _description(built, folder, model).modelVariables
                    if v.causality == "independent"]


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


#: A generic point of the plant: every mode, the tip mass and the hub friction in (the
#: declaration holds for every parameter value: a term a zero parameter removes is listed),
#: a state and torques that make no term vanish (the torque below saturation).
PARAMETERS = {"n_modes": max_modes(), "m_tip": 0.1, "b_hub": 0.01}
STATE = [0.3, 0.7, 0.01, -0.02, 0.005, 0.1, -0.2, 0.05][:2 + 2 * max_modes()]
INPUTS = {"tau": 1.3, "tau_ext": 0.2}


class MeView:
    """The ME plant (FMI 2.0 or 3.0) in continuous-time mode at the generic point, read
    through FMPy: its outputs and derivatives after a state, an input or the time changes."""

    def __init__(self, path: Path) -> None:
        md = read_model_description(str(path))
        self.fmi3 = md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unknowns = [*md.outputs, *md.derivatives]
        self.states = [d.variable.derivative.name for d in md.derivatives]
        kind = FMU3Model if self.fmi3 else FMU2Model
        token = {"guid": md.guid}
        self.fmu = kind(**token, unzipDirectory=extract(str(path)),
                        modelIdentifier=md.modelExchange.modelIdentifier)
        self.fmu.instantiate()
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self._set_integer("n_modes", PARAMETERS["n_modes"])
        self._set("m_tip", PARAMETERS["m_tip"])
        self._set("b_hub", PARAMETERS["b_hub"])
        self.fmu.exitInitializationMode()
        if self.fmi3:
            self.fmu.updateDiscreteStates()
        else:
            self.fmu.newDiscreteStates()
        self.fmu.enterContinuousTimeMode()
        self.inputs = dict(INPUTS)
        for name, value in self.inputs.items():
            self._set(name, value)
        self.x = np.array(STATE)
        self.time = 0.37

    def _set(self, name: str, value: float) -> None:
        setter = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
        setter([self.vr[name]], [value])

    def _set_integer(self, name: str, value: int) -> None:
        setter = self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger
        setter([self.vr[name]], [value])

    def values(self) -> dict[str, float]:
        self.fmu.setTime(self.time)
        self.fmu.setContinuousStates(_pointer(np.ascontiguousarray(self.x)), len(self.x))
        getter = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        names = [u.variable.name for u in self.unknowns]
        return dict(zip(names, getter([self.vr[n] for n in names])))

    def moved_by(self, known: str) -> set[str]:
        """The outputs and derivatives that change when ``known`` changes."""
        before = self.values()
        if known == "time":
            self.time += 0.21
        elif known in self.states:
            self.x[self.states.index(known)] += 0.05
        else:
            self.inputs[known] += 0.5
            self._set(known, self.inputs[known])
        return {name for name, value in self.values().items() if value != before[name]}

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.mark.parametrize("folder", ["native", "fmi3"])
def test_a_known_moves_exactly_what_is_declared_to_depend_on_it(built: Path, folder: str) -> None:
    """Each state, each input and (FMI 3.0) the time in turn: the outputs and derivatives
    declared to depend on it move, the others stay bit for bit."""
    view = MeView(built / FOLDERS[folder] / "FlexibleLinkPlant.fmu")
    knowns = [*view.states, *INPUTS] + (["time"] if view.fmi3 else [])
    try:
        for known in knowns:
            declared = {u.variable.name for u in view.unknowns if known in _names(u)}
            assert view.moved_by(known) == declared, known
    finally:
        view.close()


def test_the_trace_refuses_a_branch_on_a_known() -> None:
    """A comparison of a traced number raises (traced_dependencies): a new branch on a state,
    an input or the time fails the build rather than hiding the branch it did not take."""
    x = Traced(frozenset({"theta"})) * 2.0 + 1.0
    assert knowns_of(x) == {"theta"}
    with pytest.raises(TypeError, match="branch on a traced known"):
        bool(x > 0.0)


def test_the_build_refuses_inputs_the_equations_do_not_confirm() -> None:
    """An adapter declaring tau_applied to depend on tau_ext (its equations: on tau only)
    stops the build with a message naming the variable."""
    unknown = ET.Element("Unknown", index="8", dependencies="2", dependenciesKind="dependent")
    with pytest.raises(BuildError, match="variable 8 is declared to depend on inputs"):
        declare_dependencies(unknown, frozenset({"tau"}), {"tau": "1", "tau_ext": "2"},
                              {"1", "2"})
