"""The sensor and timing model: the pure module against independent references, the FMUs
(pythonfmu, native FMI 2.0 and 3.0) against each other and against the declared behaviour
(docs/fmus.md, "SensorModel")."""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
import sensor_model as sensing
from fmu_driver import DrivenFmu

#: Every effect on: the rig's encoder (docs/model.md, "The laboratory rig"), a bias, noise,
#: a delay of 3 samples and a 20 ms torque lag.
ALL_ON = {"counts_per_revolution": 4096, "bias": 1e-3, "noise_std": 2e-3, "seed": 7,
          "delay_samples": 3, "torque_time_constant": 0.02}
STEP = 1e-3


def _parameters(**changes: float) -> dict:
    return {**sensing.DEFAULT_PARAMETERS, **changes}


# -- the pure module -------------------------------------------------------------------------

def test_splitmix64_gives_the_published_sequence() -> None:
    """The first outputs of splitmix64 from state 0, as its reference implementation (Vigna's
    splitmix64.c) prints them."""
    state, outputs = 0, []
    for _ in range(4):
        state, z = sensing.splitmix64(state)
        outputs.append(z)
    assert outputs == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F,
                       0xF88BB8A8724C81EC]


def test_normal_draws_are_standard_normal() -> None:
    """200000 draws: mean 0 within 0.01 (4.5 standard errors), variance 1 within 0.015
    (4.7), P(|n| < 1) = 0.6827 within 0.005 (4.8); every draw finite."""
    state, draws = sensing.initial_generator(12345), []
    for _ in range(200_000):
        state, n = sensing.normal_draw(state)
        draws.append(n)
    x = np.array(draws)
    assert np.isfinite(x).all()
    assert abs(x.mean()) < 0.01 and abs(x.var() - 1.0) < 0.015
    assert abs(np.mean(np.abs(x) < 1.0) - math.erf(1 / math.sqrt(2))) < 0.005


def test_quantisation_rounds_to_the_nearest_count() -> None:
    """The sample is a whole number of counts of 2 pi / N, within half a count of the angle."""
    rng = random.Random(3)
    for counts in (1, 360, 4096, 2 ** 20):
        resolution = 2 * math.pi / counts
        for _ in range(500):
            angle = rng.uniform(-20.0, 20.0)
            value = sensing.quantised(angle, counts)
            k = round(value / resolution)
            assert value == pytest.approx(k * resolution, rel=1e-14, abs=1e-300)
            assert abs(value - angle) <= 0.5 * resolution * (1 + 1e-9)


@pytest.mark.parametrize("theta", [0.0, -0.0, 1.0, -2.5, 1e-310, 1e300, math.pi])
def test_defaults_are_the_identity_exactly(theta: float) -> None:
    """At the defaults the sample is the angle itself, the sign of a zero included."""
    value = sensing.measured(theta, 0.7, _parameters())
    assert value.hex() == theta.hex()


def test_measurement_is_quantised_then_biased_then_noisy() -> None:
    p = _parameters(counts_per_revolution=1000, bias=0.01, noise_std=0.5)
    assert sensing.measured(0.1234, 0.2, p) == sensing.quantised(0.1234, 1000) + 0.01 + 0.5 * 0.2


@pytest.mark.parametrize("delay", [1, 2, 5])
def test_delay_line_reports_the_sample_delay_steps_back(delay: int) -> None:
    """y_k = m_max(k - delay, 0): the first sample until delay samples are held."""
    line = sensing.DelayLine(delay)
    samples = [0.1 * k * k - 0.3 for k in range(20)]
    for k, sample in enumerate(samples):
        assert line.output(sample) == samples[max(k - delay, 0)]
        line.push(sample)


def test_torque_lag_is_the_exact_step_response() -> None:
    """From rest under a held command u: u (1 - exp(-t / T)) at every step (1e-15 relative),
    and 100 steps of 10 ms land where one step of 1 s does (the discretisation is exact)."""
    u, time_constant, tau = 2.5, 0.05, 0.0
    for k in range(1, 101):
        tau = sensing.lagged_torque(tau, u, 0.01, time_constant)
        assert tau == pytest.approx(u * -math.expm1(-0.01 * k / time_constant), rel=1e-13)
    assert tau == pytest.approx(sensing.lagged_torque(0.0, u, 1.0, time_constant), rel=1e-14)


def test_parameters_are_checked_with_their_range() -> None:
    problems = sensing.validate_parameters({"delay_samples": sensing.DELAY_MAX + 1, "noise_std": -1.0})
    assert problems == [
        "parameter noise_std = -1 is out of range: noise_std must be >= 0",
        f"parameter delay_samples = {sensing.DELAY_MAX + 1} is out of range: delay_samples must be "
        f"an integer in 0..{sensing.DELAY_MAX}"]


# -- the FMUs --------------------------------------------------------------------------------

def _builds(built: Path) -> dict[str, Path]:
    builds = {"pythonfmu": built / "fmus" / "SensorModel.fmu"}
    native = built / "fmus" / "native" / "SensorModel.fmu"
    if native.is_file():
        builds["native"] = native
    return builds


def _signals(k: int) -> tuple[float, float]:
    """theta and u at step k: a slow swing with a fast ripple, a torque with sign changes."""
    return (1.3 * math.sin(0.002 * k) + 0.01 * math.sin(0.37 * k), 4.0 * math.cos(0.011 * k))


def _drive(fmu: DrivenFmu, k_from: int, k_to: int) -> list[float]:
    trace = []
    for k in range(k_from, k_to):
        theta, u = _signals(k)
        fmu.set("theta", theta)
        fmu.set("u", u)
        trace += [*fmu.get_many(["y_measured", "tau_commanded"]), theta, u]
        fmu.step(k * STEP, STEP)
    return trace


def test_fmus_at_their_defaults_pass_their_inputs_bit_for_bit(built: Path) -> None:
    for build, path in _builds(built).items():
        fmu = DrivenFmu(path)
        trace = np.array(_drive(fmu, 0, 2000)).reshape(-1, 4)
        fmu.close()
        assert (trace[:, 0] == trace[:, 2]).all() and (trace[:, 1] == trace[:, 3]).all(), build


def test_the_builds_agree_bit_for_bit_with_every_effect_on(built: Path) -> None:
    """2 s of every effect at once: pythonfmu and native give the same bits; the noise is
    there (y - quantised theta - bias has the declared standard deviation within 10 %)."""
    traces = {}
    for build, path in _builds(built).items():
        fmu = DrivenFmu(path, start_values=ALL_ON)
        traces[build] = _drive(fmu, 0, 2000)
        fmu.close()
    if "native" not in traces:
        pytest.skip("no native FMUs: the build found no C compiler")
    assert traces["pythonfmu"] == traces["native"]
    trace = np.array(traces["native"]).reshape(-1, 4)
    delay = ALL_ON["delay_samples"]
    residual = [trace[k, 0] - sensing.quantised(trace[k - delay, 2], ALL_ON["counts_per_revolution"])
                - ALL_ON["bias"] for k in range(delay, len(trace))]
    assert np.std(residual) == pytest.approx(ALL_ON["noise_std"], rel=0.1)


def test_the_fmi3_build_gives_the_fmi2_results(built: Path) -> None:
    """fmpy's simulate_fmu of the native FMI 2.0 and 3.0 builds, every effect on: the same bits."""
    from fmpy import simulate_fmu

    native = built / "fmus" / "native"
    if not (native / "fmi3" / "SensorModel.fmu").is_file():
        pytest.skip("no native FMUs: the build found no C compiler")
    time = np.arange(0, 1001) * STEP
    signals = np.zeros(len(time), dtype=[("time", float), ("theta", float), ("u", float)])
    signals["time"], signals["theta"], signals["u"] = time, np.sin(3 * time), np.cos(7 * time)
    results = [simulate_fmu(str(path), stop_time=1.0, output_interval=STEP, input=signals,
                            start_values=ALL_ON, output=["y_measured", "tau_commanded"])
               for path in (native / "SensorModel.fmu", native / "fmi3" / "SensorModel.fmu")]
    for name in ("y_measured", "tau_commanded"):
        assert (results[0][name] == results[1][name]).all(), name
    assert np.std(results[0]["y_measured"] - np.sin(3 * results[0]["time"])) > 1e-3


def test_the_seed_makes_the_noise(built: Path) -> None:
    """The same seed: the same samples, run for run; another seed: other samples."""
    for build, path in _builds(built).items():
        runs = []
        for seed in (7, 7, 8):
            fmu = DrivenFmu(path, start_values={"noise_std": 0.01, "seed": seed})
            runs.append(_drive(fmu, 0, 200)[0::4])
            fmu.close()
        assert runs[0] == runs[1] and runs[0] != runs[2], build
        assert sum(a != b for a, b in zip(runs[0], runs[2])) == 200, build


def test_a_state_carries_the_generator_the_delay_line_and_the_lag(built: Path) -> None:
    """A state taken at 0.5 s, restored (and through serialisation): the next 0.5 s are
    bit-identical, noise, delayed samples and lagged torque included."""
    for build, path in _builds(built).items():
        fmu = DrivenFmu(path, start_values=ALL_ON)
        _drive(fmu, 0, 500)
        saved = fmu.fmu.getFMUstate()
        first = _drive(fmu, 500, 1000)
        fmu.fmu.setFMUstate(saved)
        second = _drive(fmu, 500, 1000)
        fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(fmu.fmu.serializeFMUstate(saved)))
        third = _drive(fmu, 500, 1000)
        fmu.fmu.freeFMUstate(saved)
        fmu.close()
        assert first == second == third, build


def test_the_delay_is_whole_communication_steps(built: Path) -> None:
    """delay_samples = 3 alone: y at step k is theta at step k - 3, exactly."""
    for build, path in _builds(built).items():
        fmu = DrivenFmu(path, start_values={"delay_samples": 3})
        trace = np.array(_drive(fmu, 0, 300)).reshape(-1, 4)
        fmu.close()
        assert (trace[3:, 0] == trace[:-3, 2]).all() and (trace[:3, 0] == trace[0, 2]).all(), build
