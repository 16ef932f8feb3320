"""Shared test set-up.

The pure modules under fmus/*/ are shipped inside the FMUs as top-level modules, so the tests
import them the same way: each FMU source folder is put on sys.path here.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
for folder in ("common", "plant", "controller", "reference"):
    path = str(REPO_ROOT / "fmus" / folder)
    if path not in sys.path:
        sys.path.insert(0, path)


import os  # noqa: E402
import subprocess  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build every FMU (and .ssp archive) from the current sources, once per test session.

    The build runs as its own process through the ``flexcosim build`` command line, so the
    tests exercise the command users run and the test process does not import the staged
    adapters. Set FLEXCOSIM_BUILD_DIR to reuse an existing build folder instead.
    """
    reuse = os.environ.get("FLEXCOSIM_BUILD_DIR")
    if reuse:
        return Path(reuse)
    out = tmp_path_factory.mktemp("build")
    subprocess.run(
        [sys.executable, "-m", "flexcosim", "build", "--out", str(out)],
        check=True, cwd=REPO_ROOT, capture_output=True, text=True,
    )
    return out


@pytest.fixture(scope="session")
def plant_fmu(built: Path) -> Path:
    """Path of the freshly built FlexibleLinkPlant.fmu."""
    return built / "fmus" / "FlexibleLinkPlant.fmu"
