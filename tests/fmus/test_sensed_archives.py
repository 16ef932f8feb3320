"""The archives with the SensorModel between plant and controller (docs/fmus.md#the-sensor-in-
the-loop): at its defaults the sensed Example 1 gives the results of Example 1, bit
for bit; with noise, runs are reproducible by seed and the two builds agree bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sensor_model as sensing

from flexcosim import api
from flexcosim.packaging.fmus import law_suffixes

LAWS = tuple(law_suffixes().values())
NOISE = ["sensor.noise_std=0.001", "sensor.counts_per_revolution=4096", "sensor.delay_samples=1"]


def _native(built: Path) -> Path:
    folder = built / "ssp" / "native"
    if not folder.is_dir():
        pytest.skip("no native archives: the build found no C compiler")
    return folder


def _run(archive: Path, tmp_path: Path, name: str, **options) -> tuple[api.RunResult, bytes]:
    result = api.run(archive, output=str(tmp_path / f"{name}.csv"), **options)
    assert result.ok, result.error
    return result, (tmp_path / f"{name}.csv").read_bytes()


@pytest.mark.parametrize("suffix", LAWS)
def test_the_sensor_at_its_defaults_changes_no_bit(built: Path, tmp_path: Path, suffix: str) -> None:
    """5 s of example1-<law>-sensed.ssp (native) against example1-<law>.ssp, Gauss-Seidel:
    every column the two share is identical bit for bit, and the sensor passes theta and u on
    unchanged."""
    native = _native(built)
    plain, _ = _run(native / f"example1-{suffix}.ssp", tmp_path, "plain", stop_time=5.0)
    sensed, _ = _run(native / f"example1-{suffix}-sensed.ssp", tmp_path, "sensed", stop_time=5.0)
    assert set(sensed.columns) - set(plain.columns) == {"sensor.y_measured", "sensor.tau_commanded"}
    for column in plain.columns:
        assert plain[column].tobytes() == sensed[column].tobytes(), column
    assert sensed["sensor.y_measured"].tobytes() == sensed["plant.theta"].tobytes()
    assert sensed["sensor.tau_commanded"].tobytes() == sensed["controller.u"].tobytes()


def test_the_pythonfmu_sensed_archive_changes_no_bit_either(built: Path, tmp_path: Path) -> None:
    plain, _ = _run(built / "ssp" / "example1-cf-atsmc.ssp", tmp_path, "plain", stop_time=2.0)
    sensed, _ = _run(built / "ssp" / "example1-cf-atsmc-sensed.ssp", tmp_path, "sensed", stop_time=2.0)
    for column in plain.columns:
        assert plain[column].tobytes() == sensed[column].tobytes(), column


def test_under_jacobi_the_sensor_is_one_more_step(built: Path, tmp_path: Path) -> None:
    """Jacobi reads every output before it sets any input: the sensor's output at t_k was
    computed from theta(t_(k-1)), so the controller sees the hub angle one step late."""
    sensed, _ = _run(_native(built) / "example1-ladrc-sensed.ssp", tmp_path, "jacobi",
                     stop_time=1.0, algorithm="jacobi")
    assert sensed["sensor.y_measured"][1:].tobytes() == sensed["plant.theta"][:-1].tobytes()


def test_noise_is_reproducible_by_seed_and_the_builds_agree(built: Path, tmp_path: Path) -> None:
    """Encoder, noise and one sample of delay on, 2 s of the sensed law 2: two runs with seed 7
    write the same bytes, seed 8 other ones; the pythonfmu archive writes the native one's."""
    native = _native(built) / "example1-cf-atsmc-sensed.ssp"
    first, first_bytes = _run(native, tmp_path, "a", stop_time=2.0, set=[*NOISE, "sensor.seed=7"])
    _, again = _run(native, tmp_path, "b", stop_time=2.0, set=[*NOISE, "sensor.seed=7"])
    _, other_bytes = _run(native, tmp_path, "c", stop_time=2.0, set=[*NOISE, "sensor.seed=8"])
    assert first_bytes == again and first_bytes != other_bytes
    encoder = [sensing.quantised(theta, 4096) for theta in first["plant.theta"][:-1]]
    noise = first["sensor.y_measured"][1:] - np.array(encoder)   # one sample late
    assert np.std(noise) == pytest.approx(1e-3, rel=0.15)
    _, python = _run(built / "ssp" / "example1-cf-atsmc-sensed.ssp", tmp_path, "python",
                     stop_time=2.0, set=[*NOISE, "sensor.seed=7"])
    assert python == first_bytes
