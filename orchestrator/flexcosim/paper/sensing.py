"""Sensing profiles of ``flexcosim paper --sensing``: the paper's claims under a real sensor.

A profile is a set of the SensorModel's parameters (docs/fmus.md#sensormodelfmu), applied to
the archives with the sensor (``example1-<law>-sensed.ssp``): ``ideal`` (the sensor at its
defaults: the paper's exact measurement), ``encoder`` (the laboratory rig's encoder,
ssp/rig-sensor.ssv), ``encoder+noise`` (plus white noise as large as the quantisation's own
error, c / sqrt(12) for a count c) and ``encoder+noise+delay`` (plus one sample of delay).
Each profile sets all three of those parameters, so that it means the same on the rig's
archives (``rig-<law>.ssp``, whose sensor is the encoder as built).
``sensing_table`` compares the laws across profiles (docs/paper-examples.md#under-sensing).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

from flexcosim.packaging.fmus import SSP_SOURCES
from flexcosim.system.ssp import read_ssv

#: The profiles, in the order they add effects.
PROFILE_NAMES = ("ideal", "encoder", "encoder+noise", "encoder+noise+delay")


@functools.cache
def sensing_profiles() -> dict[str, dict[str, float]]:
    """Profile name -> the SensorModel parameters it sets (read from ssp/ on first use)."""
    counts = int(read_ssv(SSP_SOURCES / "rig-sensor.ssv")["counts_per_revolution"])
    ideal = {"counts_per_revolution": 0, "noise_std": 0.0, "delay_samples": 0}
    encoder = {**ideal, "counts_per_revolution": counts}
    noise = {**encoder, "noise_std": 2 * math.pi / counts / math.sqrt(12.0)}
    return dict(zip(PROFILE_NAMES, (ideal, encoder, noise, {**noise, "delay_samples": 1})))


def profile_parameters(name: str) -> dict[str, float]:
    """The sensor parameters of profile ``name``; ValueError in one line if there is none."""
    profiles = sensing_profiles()
    if name not in profiles:
        raise ValueError(f"--sensing {name}: not a sensing profile; the profiles are "
                         f"{', '.join(profiles)}")
    return dict(profiles[name])


def sensing_table(results: dict, claims: dict) -> list[str]:
    """sensing.md's lines: per profile and law the RMS error, the control's total variation
    rate and max |u|; then each of the paper's claims, whether it holds, per profile.
    ``results``: profile -> ExampleResult; ``claims``: profile -> its list of Claim."""
    lines = ["| profile | law | RMS error [rad] | total variation of u [N.m/s] | max abs(u) [N.m] |",
             "|---|---|---|---|---|"]
    for profile, result in results.items():
        for run in result.runs:
            m = run.metrics
            lines.append(f"| {profile} | {run.law} {run.name} | {m.rms_error:.3g} | "
                         f"{m.total_variation_rate:.4g} | {m.max_abs_u:.3g} |")
    if any(claims.values()):
        profiles = [p for p in results if claims.get(p)]
        lines += ["", "| claim | " + " | ".join(profiles) + " |",
                  "|---|" + "---|" * len(profiles)]
        for index, claim in enumerate(claims[profiles[0]]):
            verdicts = ["yes" if claims[p][index].holds else "no" for p in profiles]
            lines.append(f"| {claim.claim} | " + " | ".join(verdicts) + " |")
    return lines


def sensed_archive(build: Path, example: int, suffix: str, rig: bool = False) -> Path:
    """The archive with the sensor of an example and law (with ``rig``: the laboratory rig's,
    ``rig-<law>.ssp``, which scales Example 1); FileNotFoundError in one line."""
    if rig and example != 1:
        raise ValueError(f"--rig with --example {example}: the rig's archives scale Example 1")
    name = f"rig-{suffix}.ssp" if rig else f"example{example}-{suffix}-sensed.ssp"
    archive = build / "ssp" / name
    if not archive.exists():
        raise FileNotFoundError(f"--sensing: {archive} does not exist (the archives with the "
                                "sensor are Example 1's; run `flexcosim build` first)")
    return archive
