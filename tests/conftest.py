"""Shared test set-up.

The pure modules under fmus/*/ are shipped inside the FMUs as top-level modules, so the tests
import them the same way: each FMU source folder is put on sys.path here, and tests/helpers/
(the helpers the tests of every room share). The tests are laid out by the room of flexcosim
they exercise (docs/architecture.md): tests/<room>/test_*.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
FOLDERS = [REPO_ROOT / "fmus" / f for f in ("common", "plant", "controller", "reference", "sensor")]
for path in [str(folder) for folder in FOLDERS] + [str(REPO_ROOT / "tests" / "helpers")]:
    if path not in sys.path:
        sys.path.insert(0, path)


import hashlib  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402

import pytest  # noqa: E402

_BUILD_DIGEST = pytest.StashKey[tuple[Path, str]]()


def pytest_configure(config: pytest.Config) -> None:
    """The outside hosts' plugin (tests/helpers/outside_hosts.py): a run given OMSimulator or
    fmusim fails when a test needing it is skipped."""
    import outside_hosts

    if not config.pluginmanager.has_plugin("outside_hosts"):
        config.pluginmanager.register(outside_hosts, "outside_hosts")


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
def c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/helpers/fmi_c_host.c compiled against FMPy's FMI headers: a host in plain C."""
    from flexcosim.c_toolchain import c_compiler, fmi_headers

    compiler = c_compiler()
    if compiler is None:
        pytest.skip("no C compiler (cc) on PATH")
    headers = fmi_headers()
    program = tmp_path_factory.mktemp("c-host") / "fmi_c_host"
    subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1",
                    f"-I{headers}", "-o", str(program), str(REPO_ROOT / "tests" / "helpers" / "fmi_c_host.c"),
                    "-ldl"], check=True, capture_output=True, text=True)
    return program


@pytest.fixture(scope="session")
def plant_fmu(built: Path) -> Path:
    """Path of the freshly built FlexibleLinkPlant.fmu."""
    return built / "fmus" / "FlexibleLinkPlant.fmu"


def _tree_digest(folder: Path) -> str:
    """A digest of every file under ``folder`` (names and contents)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(folder)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def pytest_sessionstart(session: pytest.Session) -> None:
    """A reused build folder (FLEXCOSIM_BUILD_DIR, as ``make test`` sets it) is read-only to
    the tests: its digest is taken here and compared at the end of the session."""
    reuse = os.environ.get("FLEXCOSIM_BUILD_DIR")
    if reuse and Path(reuse).is_dir():
        session.config.stash[_BUILD_DIGEST] = (Path(reuse), _tree_digest(Path(reuse)))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the session if a test wrote into the reused build folder."""
    before = session.config.stash.get(_BUILD_DIGEST, None)
    if before is not None and _tree_digest(before[0]) != before[1]:
        print(f"\nerror: a test changed the build folder {before[0]} "
              "(tests must copy what they change)", file=sys.stderr)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(scope="session")
def pd_controller(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The PD controller FMU of tests/helpers/byo_fmus.py, built once per session, and its
    faulty variants: "good", "wrong_unit" (u in rad), "missing" (no tau_applied input)."""
    from byo_fmus import pd_controller_fmu

    folder = tmp_path_factory.mktemp("pd-controller")
    return {"good": pd_controller_fmu(folder / "good"),
            "wrong_unit": pd_controller_fmu(folder / "wrong-unit", unit={"u": "rad"}),
            "missing": pd_controller_fmu(folder / "missing", rename={"tau_applied": "tau_measured"})}
