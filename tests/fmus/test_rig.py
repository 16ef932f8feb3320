"""The laboratory-rig preset (docs/model.md#the-laboratory-rig, docs/controller.md#gains-for-the-
rig): its parameters from the published constants, its gains by the documented procedure, and
its archives tracking the scaled Example 1 reference through the rig's encoder."""

from __future__ import annotations

import math
from pathlib import Path

import flexcosim_parameters as declared
import flexlink_dynamics as dyn
import neso_atsmc_laws
import numpy as np
import pytest

from flexcosim import api
from flexcosim.packaging.fmus import SSP_SOURCES, law_suffixes
from flexcosim.paper.sensing import PROFILE_NAMES, profile_parameters
from flexcosim.system.ssp import read_ssv

OZ_IN = 0.2780139 * 0.0254  # oz-force inch in N.m (Quanser's K_OZ2N * K_IN2M)

#: The published constants (docs/model.md#the-laboratory-rig): the SRV02's in high gear with
#: tachometer, the flexible link's, the amplifier's and the DAC's.
SRV02 = {"Rm": 2.6, "kt": 1.088 * OZ_IN, "km": 0.804e-3 * 60 / (2 * math.pi), "Kg": 70,
         "eta_g": 0.90, "eta_m": 0.69, "Jm": (5.523e-5 + 1e-5) * OZ_IN, "Beq": 15e-3,
         "Jg": 0.005 * (0.5 / 2 * 0.0254) ** 2 / 2 + 2 * 0.030 * (1.5 / 2 * 0.0254) ** 2 / 2
         + 0.083 * (2.5 / 2 * 0.0254) ** 2 / 2, "J_module": 0.0002}
LINK = {"L": 15 * 0.0254, "m": 0.065, "f1": 3.0}
V_MAX, I_MAX = 10.0, 4.0

#: The time scale of the gains: the rig's first hub-free mode over Example 1's (28.47 / 10.05).
TIME_SCALE = 2.8

#: law -> gains with a unit of time and the power of 1/s each scales with (the gain's unit).
SCALED_GAINS = {"ki": 1.0, "kd": -1.0, "m1": 1.0, "m2": 1.9, "ell": -2.0, "st_c": 5 / 3,
                "st_a0": 2.0, "st_a_min": 2.0, "st_omega": 3.0, "st_eps": 1.0, "adrc_wc": 1.0}
PID_GAINS = {"pid_kp": 2.0, "pid_ki": 3.0, "pid_kd": 1.0}


def _ssv(name: str) -> dict:
    return read_ssv(SSP_SOURCES / name)


def test_the_plant_set_is_the_published_rig() -> None:
    """Each plant parameter from the sources' constants, within the 4 digits the set keeps."""
    s = SRV02
    rho = LINK["m"] / LINK["L"]
    omega1 = 2 * math.pi * LINK["f1"]
    expected = {
        "J_hub": s["Kg"] ** 2 * s["Jm"] * s["eta_g"] + s["Jg"] + s["J_module"],
        "L": LINK["L"], "rho": rho,
        "EI": (omega1 * LINK["L"] ** 2 / dyn.MODE_ROOTS[0] ** 2) ** 2 * rho,
        "b_hub": s["Beq"] + s["eta_g"] * s["eta_m"] * s["kt"] * s["km"] * s["Kg"] ** 2 / s["Rm"],
        "tau_max": s["eta_g"] * s["eta_m"] * s["kt"] * s["Kg"] * min(V_MAX / s["Rm"], I_MAX),
    }
    plant = _ssv("rig-plant.ssv")
    for name, value in expected.items():
        assert plant[name] == pytest.approx(value, rel=5e-4), name
    assert plant["tau_min"] == -plant["tau_max"]
    assert _ssv("rig-sensor.ssv") == {"counts_per_revolution": 4 * 1024}


def test_the_gains_follow_the_documented_procedure() -> None:
    """g0 = 1/M_r*(0) of the rig's plant; observer poles 1/delta at 4x its second hub-free mode
    (within 5 %, as Example 1's 200 rad/s against 49.7); the time scale the ratio of the first
    hub-free modes (within 2 %); gains of laws 2-5 scaled by it to their power of 1/s, the
    PID's torque gains also by the ratio of the M_r*(0); law 1's kept."""
    example = dyn.FlexibleLinkModel({})
    rig = dyn.FlexibleLinkModel({k: v for k, v in _ssv("rig-plant.ssv").items()
                                 if k in dyn.DEFAULT_PARAMETERS})
    ours = _ssv("rig-controller.ssv")
    table = _ssv("example1-controller.ssv")
    assert ours["g0"] == pytest.approx(rig.g0, rel=2e-5)  # the 5 digits the set keeps
    modes = dyn.linearised_frequencies(rig), dyn.linearised_frequencies(example)
    assert 1 / ours["delta"] == pytest.approx(4 * modes[0][1], rel=0.05)
    assert TIME_SCALE == pytest.approx(modes[0][0] / modes[1][0], rel=0.02)
    defaults = {**api_defaults(), **table}
    for name, power in SCALED_GAINS.items():
        assert ours[name] == pytest.approx(defaults[name] * TIME_SCALE ** power, rel=2e-3), name
    for name, power in PID_GAINS.items():
        expected = defaults[name] * TIME_SCALE ** power * rig.mr0 / example.mr0
        assert ours[name] == pytest.approx(expected, rel=2e-3), name
    assert ours["pid_u_limit"] == _ssv("rig-plant.ssv")["tau_max"]
    assert not {"beta1", "beta2", "K", "eta", "lambda", "zeta"} & set(ours)  # law 1's kept


def api_defaults() -> dict:
    """The controller's declared defaults (Table 1's where the paper gives them)."""
    return declared.defaults(neso_atsmc_laws.PARAMETERS)


#: (law, profile) -> the RMS error [rad] after 5 s of the rig's 20 s (measured:
#: docs/controller.md#gains-for-the-rig); a run must stay within 3.5 x it.
MEASURED = {
    "atsmc": (1.2e-5, 0.035, 0.035, 0.036), "cf-atsmc": (6.9e-5, 2.9e-4, 4.2e-4, 1.5e-3),
    "astsmc": (3.6e-3, 8.5e-4, 8.6e-4, 1.8e-3), "ladrc": (4.5e-3, 4.6e-3, 4.6e-3, 4.4e-3),
    "pid": (6.6e-3, 6.7e-3, 6.7e-3, 6.7e-3)}


def _profile(name: str) -> list[str]:
    """--set options of a sensing profile on a rig archive (whose sensor has the encoder)."""
    values = profile_parameters(name) or {"counts_per_revolution": 0}
    return [f"sensor.{key}={value!r}" for key, value in values.items()]


@pytest.mark.parametrize("profile", PROFILE_NAMES)
@pytest.mark.parametrize("suffix", list(law_suffixes().values()))
def test_every_rig_archive_tracks_under_every_sensing_profile(built: Path, suffix: str,
                                                              profile: str) -> None:
    archive = built / "ssp" / "native" / f"rig-{suffix}.ssp"
    if not archive.is_file():
        pytest.skip("no native archives: the build found no C compiler")
    result = api.run(archive, stop_time=20.0, set=_profile(profile))
    assert result.ok, result.error
    late = result["time"] >= 5.0
    error = (result["plant.theta"] - result["reference.r"])[late]
    assert np.sqrt(np.mean(error ** 2)) <= 3.5 * MEASURED[suffix][PROFILE_NAMES.index(profile)]
    assert np.max(np.abs(result["plant.tau_applied"])) <= 1.285
    if profile == "encoder":  # the archive as built: every sample a whole count
        counts = result["sensor.y_measured"] / (2 * math.pi / 4096)
        assert np.allclose(counts, np.round(counts), atol=1e-6)
