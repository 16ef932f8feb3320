"""Our FMUs in the Reference-FMUs' fmusim (docs/hosting.md#hosts-tried-and-what-came-out).

fmusim is a C host of FMI 2.0 and 3.0 that runs one FMU; ``FLEXCOSIM_FMUSIM`` names it
(``.ci/run`` sets it to the prebuilt v0.0.39; it needs Debian's libminizip1 and libxml2, which
``make`` installs). Without it these tests skip with the reason; a run given it fails if one is
skipped (tests/helpers/outside_hosts.py). Each FMU of each build (pythonfmu FMI 2.0, with
libpython preloaded; native FMI 2.0 and 3.0) runs alone as co-simulation and is compared with
FMPy's ``simulate_fmu`` of the same FMU and inputs; the native FMI 2.0 plant also runs as Model
Exchange under fmusim's CVODE (the FMI 3.0 plant's: tests/fmus/test_native_fmi3.py).
"""

from __future__ import annotations

import os
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from outside_hosts import host_program

pytestmark = pytest.mark.host("fmusim")


@pytest.fixture(autouse=True)
def _needs_fmusim() -> None:
    """Skip (with the reason) before any of our own runs when the host is not given."""
    host_program("fmusim")

BUILDS = {"pythonfmu": "", "native": "native", "native-fmi3": "native/fmi3"}
#: Each FMU with constant inputs inside its ranges (the plant's torque beyond its 10 N.m bound).
FMUS = {
    "FlexibleLinkPlant": {"tau": 12.0},
    "NesoAtsmcController": {"y": 0.1, "r": 0.5, "dr": 0.2, "ddr": -0.1, "tau_applied": 1.0},
    "ReferenceGenerator": {},
}
STOP, INTERVAL = 1.0, 0.01


def _fmusim(fmu: Path, out: Path, options: list[str], starts: dict[str, float]) -> np.ndarray:
    libpython = os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))
    command = [host_program("fmusim"), *options, "--stop-time", str(STOP),
               "--output-interval", str(INTERVAL), "--output-file", str(out)]
    for name, value in starts.items():
        command += ["--start-value", name, repr(value)]
    done = subprocess.run([*command, str(fmu)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, LD_PRELOAD=libpython))   # pythonfmu FMUs: C host
    assert done.returncode == 0, done.stdout + done.stderr
    return np.genfromtxt(out, delimiter=",", names=True)


def _relative_difference(theirs: np.ndarray, ours: np.ndarray, name: str) -> float:
    return float(np.max(np.abs(theirs[name] - ours[name])) / max(np.max(np.abs(ours[name])), 1e-300))


@pytest.mark.parametrize("build", list(BUILDS))
@pytest.mark.parametrize("model", list(FMUS))
def test_fmusim_co_simulation_is_fmpys(built: Path, tmp_path: Path, build: str, model: str) -> None:
    """Both hosts step the FMU from 0 to 1 s by 10 ms with the same inputs. Measured: every
    output within 6e-16 of its peak (the hosts' communication times differ by up to 5.6e-17 s,
    their own time arithmetic, and fmusim's CSV holds 16 significant digits); 1e-12 leaves a
    margin of 1,000 and is far below a step skipped or repeated (theta moves by about 1e-2 of
    its peak in 10 ms)."""
    from fmpy import simulate_fmu

    fmu = built / "fmus" / BUILDS[build] / f"{model}.fmu"
    starts = FMUS[model]
    theirs = _fmusim(fmu, tmp_path / "fmusim.csv", ["--interface-type", "cs"], starts)
    ours = simulate_fmu(str(fmu), stop_time=STOP, output_interval=INTERVAL, start_values=starts,
                        fmi_type="CoSimulation")
    assert len(theirs) == len(ours) == round(STOP / INTERVAL) + 1
    assert np.max(np.abs(theirs["time"] - ours["time"])) <= 1e-15
    outputs = [name for name in theirs.dtype.names if name != "time"]
    assert outputs and set(outputs) <= set(ours.dtype.names)
    for name in outputs:
        assert _relative_difference(theirs, ours, name) <= 1e-12, name
    if model == "FlexibleLinkPlant":
        assert np.all(theirs["tau_applied"] == 10.0)         # the start value reached the FMU


def test_fmusim_model_exchange_plant_under_cvode_is_the_co_simulation_plant(
        built: Path, tmp_path: Path) -> None:
    """The native FMI 2.0 plant as Model Exchange under fmusim's CVODE (rtol 1e-10) against FMPy's
    co-simulation run of the same FMU with its Dormand-Prince integrator at rtol 1e-11, a
    constant saturated torque. The difference is CVODE's global error: measured 3.7e-11
    (theta), 5.1e-10 (dtheta), 1.0e-9 (tip deflection) of each signal's peak; 1e-7 leaves two
    decades, as for the FMI 3.0 plant."""
    from fmpy import simulate_fmu

    fmu = built / "fmus" / "native" / "FlexibleLinkPlant.fmu"
    starts = FMUS["FlexibleLinkPlant"]
    theirs = _fmusim(fmu, tmp_path / "me.csv", ["--interface-type", "me", "--solver", "cvode",
                                                "--tolerance", "1e-10"], starts)
    ours = simulate_fmu(str(fmu), stop_time=STOP, output_interval=INTERVAL, fmi_type="CoSimulation",
                        start_values={**starts, "integrator": 2, "rtol": 1e-11, "atol": 1e-13})
    assert len(theirs) == len(ours)
    for name in ("theta", "dtheta", "tip_deflection"):
        assert _relative_difference(theirs, ours, name) <= 1e-7, name
    assert _relative_difference(theirs, ours, "theta") > 0.0     # not the co-simulation itself


def _fmusim_fails(fmu: Path, options: list[str], folder: Path) -> str:
    done = subprocess.run([host_program("fmusim"), *options, "--stop-time", "0.1", str(fmu)],
                          cwd=folder, capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stdout + done.stderr          # fmusim's status of an error
    return done.stdout + done.stderr


@pytest.mark.parametrize("fmi", ["fmi2", "fmi3"])
def test_fmusim_refusals_as_documented(built: Path, tmp_path: Path, fmi: str) -> None:
    """docs/hosting.md#fmi-30: ME of the reference is refused by fmusim itself; its FMU-state
    file is written, then fmusim hands the state itself to the free function, where the address
    of its state variable belongs, which the FMU refuses in a line; event mode (FMI 3.0) is
    refused at instantiation."""
    folder = built / "fmus" / "native" / ("fmi3" if fmi == "fmi3" else "")
    output = _fmusim_fails(folder / "ReferenceGenerator.fmu", ["--interface-type", "me"], tmp_path)
    assert "Selected interface type is not supported by the FMU." in output
    state = tmp_path / "state.bin"
    output = _fmusim_fails(folder / "FlexibleLinkPlant.fmu",
                           ["--interface-type", "cs", "--final-fmu-state-file", str(state)], tmp_path)
    free = "fmi3FreeFMUState" if fmi == "fmi3" else "fmi2FreeFMUstate"
    assert (f"FlexibleLinkPlant 'instance1': {free}: given an FMU state where the address of the "
            "host's state variable belongs (nothing freed or written)") in output
    assert state.stat().st_size > 0
    if fmi == "fmi3":
        output = _fmusim_fails(folder / "FlexibleLinkPlant.fmu",
                               ["--interface-type", "cs", "--event-mode-used"], tmp_path)
        assert ("fmi3InstantiateCoSimulation: eventModeUsed, but hasEventMode is false") in output
