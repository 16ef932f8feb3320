"""The whole build: the pythonfmu FMUs, the paper's .ssp archives and their native twins
(FMI 2.0 and FMI 3.0).

``flexcosim build`` and :func:`flexcosim.build_fmus` call this; docs/fmus.md says what is built.
"""

from __future__ import annotations

from pathlib import Path

from flexcosim.packaging.fmus import FMU_SPECS, build_fmu, build_sensed_systems, build_systems
from flexcosim.packaging.native import build_native
from flexcosim.packaging.native_fmi3 import build_native_fmi3


def build_all(out: Path) -> list[Path]:
    """Build every FMU into ``out/fmus``, the paper's .ssp archives and those with the sensor
    (the sensed Example 1 and the rig's) into ``out/ssp``."""
    fmus = [build_fmu(spec, out / "fmus") for spec in FMU_SPECS]
    return [*fmus, *build_systems(out / "ssp", out / "fmus"),
            *build_sensed_systems(out / "ssp", out / "fmus"), *build_native(out),
            *build_native_fmi3(out)]
