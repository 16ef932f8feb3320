"""The native plant's Model Exchange interface: the same FMU, integrated by the host.

References: (1) the plant's own co-simulation step: RK4 written here over the ME derivatives
must give the CS doStep's state bit for bit (the derivatives are the function the step
integrates); (2) the CS plant with its adaptive Dormand-Prince integrator at a tight tolerance,
against FMPy's CVODE on the ME interface, on a saturated chirp held between input changes
(docs/hosting.md, "Model Exchange": the tolerance and its origin).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.validation import validate_fmu
from fmu_driver import DrivenFmu

from flexcosim.packaging.native_me import max_modes, states

PLANT = "FlexibleLinkPlant.fmu"


@pytest.fixture(scope="module")
def plant(built: Path) -> Path:
    """The native plant FMU, or a skip if this machine has no C compiler."""
    path = built / "fmus" / "native" / PLANT
    if not path.is_file():
        pytest.skip("no native FMUs: the build found no C compiler")
    return path


def test_one_fmu_declares_model_exchange_and_cosimulation(plant: Path) -> None:
    md = read_model_description(str(plant))
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier
    n_states = 2 + 2 * max_modes()
    assert len(md.derivatives) == n_states == len(states())
    assert md.numberOfEventIndicators == 0
    state_names = [d.variable.derivative.name for d in md.derivatives]
    assert state_names[:2] == ["theta", "dtheta"]
    assert [d.variable.name for d in md.derivatives][:2] == ["dtheta", "ddtheta"]
    assert validate_fmu(str(plant)) == []


def _pointer(array: np.ndarray) -> ctypes.POINTER(ctypes.c_double):
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class MePlant:
    """The plant's ME interface driven by hand through FMPy's FMU2Model."""

    def __init__(self, path: Path, start_values: dict[str, float]) -> None:
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.nx = len(md.derivatives)
        self.fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.modelExchange.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in start_values.items():
            setter = self.fmu.setInteger if name in ("integrator", "n_modes") else self.fmu.setReal
            setter([self.vr[name]], [type(value)(value)])
        self.fmu.exitInitializationMode()
        self.fmu.newDiscreteStates()
        self.fmu.enterContinuousTimeMode()

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self.fmu.setTime(t)
        self.fmu.setContinuousStates(_pointer(np.ascontiguousarray(x)), self.nx)
        dx = np.zeros(self.nx)
        self.fmu.getDerivatives(_pointer(dx), self.nx)
        return dx


def _rk4_over_me(me: MePlant, x: np.ndarray, t: float, h: float) -> np.ndarray:
    """One RK4 step with plant.c's operations in its order (rk4_advance, one substep)."""
    half, h6 = 0.5 * h, h / 6.0
    k1 = me.derivatives(t, x)
    k2 = me.derivatives(t + half, x + half * k1)
    k3 = me.derivatives(t + half, x + half * k2)
    k4 = me.derivatives(t + h, x + h * k3)
    return x + h6 * (k1 + 2.0 * (k2 + k3) + k4)


@pytest.mark.parametrize("n_modes", [2, 3])
def test_rk4_over_the_me_derivatives_is_the_cs_step_bit_for_bit(plant: Path, n_modes: int) -> None:
    h = 1e-3
    values = {"n_modes": n_modes, "m_tip": 0.1, "b_hub": 0.01, "integrator": 1,
              "max_internal_step": h}
    cs = DrivenFmu(plant, start_values=values)
    me = MePlant(plant, values)
    x = np.zeros(me.nx)
    me.fmu.getContinuousStates(_pointer(x), me.nx)
    state_names = [s for s, _, _ in states()]
    for k in range(200):
        t = k * h
        tau = 14.0 * np.sin(9.0 * t)  # beyond tau_max = 10: saturated half of the time
        cs.set("tau", tau)
        me.fmu.setReal([me.vr["tau"]], [tau])
        cs.step(t, h)
        x = _rk4_over_me(me, x, t, h)
        assert cs.get_many(state_names) == list(x), f"step {k}"
    cs.close()


def _chirp(times: np.ndarray) -> np.ndarray:
    """12 N.m from 0.2 to 2.2 Hz over 3 s: beyond both saturation bounds (-10.5, 10 N.m)."""
    return 12.0 * np.sin(2.0 * np.pi * (0.2 * times + (2.0 / 6.0) * times ** 2))


#: CVODE's relative tolerance; FMPy sets atol = rtol x nominal of each state.
CVODE_RTOL = 1e-9
#: The agreement asked of each compared signal, relative to its peak. CVODE controls its local
#: error to rtol (weighted by |x| + nominal); its global error is that times a growth factor of
#: the run (measured 100-250 on dtheta for rtol 1e-6..1e-10, proportional to rtol), restarted
#: at each of the 300 input changes. 1e3 x rtol leaves that factor room; the reference's own
#: error (Dormand-Prince at rtol 1e-11) is far below. A model mismatch would not shrink with
#: rtol: the error must fall with it (docs/hosting.md, "Model Exchange").
AGREEMENT = 1e3 * CVODE_RTOL
SIGNALS = ("theta", "dtheta", "tip_deflection")


def _relative_errors(me: np.ndarray, cs: np.ndarray) -> list[float]:
    return [np.abs(me[name] - cs[name]).max() / np.abs(cs[name]).max() for name in SIGNALS]


@pytest.fixture(scope="module", params=["native", "native/fmi3"], ids=["fmi2", "fmi3"])
def plant_of_each_version(plant: Path, request: pytest.FixtureRequest) -> Path:
    """The native plant of FMI 2.0 and that of FMI 3.0 (the same model and glue)."""
    return plant.parents[1] / request.param / PLANT


def test_cvode_on_the_me_plant_agrees_with_the_cs_plant_on_a_saturated_chirp(
        plant_of_each_version: Path) -> None:
    plant = plant_of_each_version
    h, stop = 0.01, 3.0
    grid = np.arange(0, round(stop / h) + 1) * h
    tau = _chirp(grid)
    assert tau.max() > 10.0 and tau.min() < -10.5
    signals = np.array(list(zip(grid, tau)), dtype=[("time", float), ("tau", float)])
    held_t = np.repeat(grid, 2)[1:-1]  # each value held over [t_k, t_k+1): events at t_k
    held = np.array(list(zip(held_t, np.repeat(tau[:-1], 2))),
                    dtype=[("time", float), ("tau", float)])
    common = {"stop_time": stop, "output_interval": h, "output": list(SIGNALS)}
    cs = simulate_fmu(str(plant), fmi_type="CoSimulation", input=signals,
                      start_values={"integrator": 2, "rtol": 1e-11, "atol": 1e-13,
                                    "max_internal_step": 1e-3}, **common)
    errors = {}
    for rtol in (100 * CVODE_RTOL, CVODE_RTOL):
        me = simulate_fmu(str(plant), fmi_type="ModelExchange", solver="CVode", input=held,
                          relative_tolerance=rtol, record_events=False, **common)
        assert np.allclose(me["time"], cs["time"], rtol=0, atol=1e-9)
        errors[rtol] = _relative_errors(me, cs)
    assert max(errors[CVODE_RTOL]) <= AGREEMENT, errors
    for coarse, fine in zip(errors[100 * CVODE_RTOL], errors[CVODE_RTOL], strict=True):
        assert fine < coarse / 10.0, errors  # the difference is CVODE's error, not the model's


FMI2_ERROR = 3


def test_me_misuse_is_refused_and_the_instance_goes_on(plant: Path) -> None:
    me = MePlant(plant, {})
    dx = np.zeros(me.nx + 1)
    with pytest.raises(FMICallException):
        me.fmu.getDerivatives(_pointer(dx), me.nx + 1)  # the wrong number of states
    with pytest.raises(FMICallException):
        me.fmu.setContinuousStates(_pointer(np.full(me.nx, np.nan)), me.nx)
    do_step = me.fmu.dll.fmi2DoStep  # a co-simulation call on an ME instance
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    assert do_step(me.fmu.component, 0.0, 1e-3, 1) == FMI2_ERROR
    assert me.derivatives(0.0, np.zeros(me.nx))[0] == 0.0  # dtheta of the state given
    me.fmu.terminate()
    me.fmu.freeInstance()
    md = read_model_description(str(plant))
    cs = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(plant)),
                   modelIdentifier=md.coSimulation.modelIdentifier)
    cs.instantiate()
    derivatives = cs.dll.fmi2GetDerivatives  # an ME call on a co-simulation instance
    derivatives.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t]
    buffer = (ctypes.c_double * me.nx)()
    assert derivatives(cs.component, buffer, me.nx) == FMI2_ERROR
    cs.freeInstance()
