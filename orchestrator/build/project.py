"""The whole build: the pythonfmu FMUs, the paper's .ssp archives and their native twins.

``flexcosim build`` and :func:`flexcosim.build` call this; docs/fmus.md says what is built.
"""

from __future__ import annotations

from pathlib import Path

from flexcosim.build.fmus import FMU_SPECS, build_fmu, build_systems
from flexcosim.build.native import build_native


def build_all(out: Path) -> list[Path]:
    """Build every FMU into ``out/fmus`` and the paper's .ssp archives into ``out/ssp``."""
    fmus = [build_fmu(spec, out / "fmus") for spec in FMU_SPECS]
    return fmus + build_systems(out / "ssp", out / "fmus") + build_native(out)
