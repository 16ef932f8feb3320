"""``flexcosim paper --sensing``: Example 1's laws under the sensing profiles
(docs/paper-examples.md#under-sensing), on the native archives with the sensor."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from flexcosim.paper.examples import run_example
from flexcosim.paper.sensing import PROFILE_NAMES, profile_parameters


def test_profiles_add_one_effect_each() -> None:
    """The rig's encoder, then noise as large as its quantisation error, then one sample."""
    profiles = [profile_parameters(name) for name in PROFILE_NAMES]
    assert profiles[0] == {"counts_per_revolution": 0, "noise_std": 0.0, "delay_samples": 0}
    assert profiles[1] == {**profiles[0], "counts_per_revolution": 4096}
    assert profiles[2]["noise_std"] == pytest.approx(2 * math.pi / 4096 / math.sqrt(12))
    assert profiles[3] == {**profiles[2], "delay_samples": 1}
    with pytest.raises(ValueError, match="--sensing perfect: not a sensing profile"):
        profile_parameters("perfect")


def test_the_ideal_profile_is_the_example_and_the_encoder_changes_it(built: Path) -> None:
    """5 s, laws 1 and 2: the ideal profile gives Example 1's metrics exactly; the encoder's
    quantisation makes law 2's control at least 10 x more active (measured over 20 s: 3.3
    against 1153 N.m/s)."""
    if not (built / "ssp" / "native").is_dir():
        pytest.skip("no native archives: the build found no C compiler")
    options = {"laws": (1, 2), "stop_time": 5.0, "native": True, "transient": 2.0}
    plain = run_example(1, built, **options)
    ideal = run_example(1, built, sensing="ideal", **options)
    encoder = run_example(1, built, sensing="encoder", **options)
    for a, b in zip(plain.runs, ideal.runs):
        assert a.metrics == b.metrics
    assert encoder.runs[1].metrics.total_variation_rate > 10 * ideal.runs[1].metrics.total_variation_rate


def test_the_command_writes_each_profile_and_the_comparison(built: Path, tmp_path: Path) -> None:
    out = tmp_path / "sensing"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "paper", "--example", "1",
                           "--build", str(built), "--native", "--stop-time", "1",
                           "--sensing", "ideal", "encoder+noise+delay", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    table = (out / "sensing.md").read_text()
    assert (out / "ideal" / "metrics.md").is_file()
    assert (out / "encoder+noise+delay" / "metrics.md").is_file()
    assert table.count("| encoder+noise+delay | ") == 4 and "| claim | ideal | encoder+noise+delay |" in table


def test_the_command_refuses_a_profile_and_example_2_in_one_line(built: Path, tmp_path: Path) -> None:
    for args, words in ((["--example", "1", "--sensing", "perfect"], "not a sensing profile"),
                        (["--example", "2", "--sensing", "ideal"], "Example 1's")):
        done = subprocess.run([sys.executable, "-m", "flexcosim", "paper", *args, "--build",
                               str(built), "--out", str(tmp_path / "x")],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 1 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert words in done.stderr


def test_the_rig_under_sensing_writes_its_claims_per_profile(built: Path, tmp_path: Path) -> None:
    """``--rig``: the laboratory rig's archives under the profiles, with the paper's claims per
    profile; its ``ideal`` profile is the rig with an exact measurement (the encoder off) and
    its ``encoder`` profile the rig as built."""
    out = tmp_path / "rig"
    done = subprocess.run([sys.executable, "-m", "flexcosim", "paper", "--example", "1", "--rig",
                           "--build", str(built), "--native", "--stop-time", "1",
                           "--sensing", "ideal", "encoder", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    table = (out / "sensing.md").read_text()
    assert table.startswith("# The laboratory rig under sensing")
    assert table.count("| encoder | ") == 4 and "| claim | ideal | encoder |" in table
    as_built = run_example(1, built, laws=(2,), stop_time=1.0, native=True, sensing="encoder",
                           rig=True)
    exact = run_example(1, built, laws=(2,), stop_time=1.0, native=True, sensing="ideal", rig=True)
    assert as_built.runs[0].metrics.total_variation_rate > exact.runs[0].metrics.total_variation_rate


def test_rig_needs_sensing_and_example_1_in_one_line(built: Path, tmp_path: Path) -> None:
    for args, words in ((["--example", "1", "--rig"], "--rig: only with --sensing"),
                        (["--example", "2", "--rig", "--sensing", "ideal"], "scale Example 1")):
        done = subprocess.run([sys.executable, "-m", "flexcosim", "paper", *args, "--build",
                               str(built), "--out", str(tmp_path / "x")],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 1 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert words in done.stderr
        assert not (tmp_path / "x").exists()
