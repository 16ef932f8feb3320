"""The paper's Example 1 in FMI hosts other than ours, each compared with our master.

Hosts (libcosim and ecos are in tests/hosts/test_other_tools.py):

- FMPy's ``simulate_fmu``, each FMU alone, its inputs a table of our master's run;
- FMPy's ``simulate_ssp`` on a shipped archive;
- the FMU Manipulation Toolbox: ``fmutool -check`` on every FMU, ``fmucontainer`` of an
  archive run in FMPy;
- a C host (tests/helpers/fmi_c_host.c) compiled here with the system C compiler against FMPy's FMI
  headers, loading the three FMUs with libpython preloaded, with the inputs set in
  initialisation mode and only after it, in every Python runtime found on the machine.

Each runs Example 1 for 5 s at 1 ms with law 2 (chattering-free ATSMC) and law 1 (ATSMC,
bounded at 1 ms under both schemes: docs/hosting.md#step-size-limits) and is compared with our
master on the host's own coupling scheme. Tolerances:

- SAME_DOUBLES = 1e-12 rad (theta), 1e-9 N.m (u): hosts that pass the FMUs the same doubles
  as our master (times k h, steps (k + 1) h - k h, the same exchange order) run the same code
  on the same numbers; measured: bit-identical (0.0) for FMPy's simulate_fmu and the C host.
  The bounds leave room for a host that forms k h differently by an ulp.
- TRACKING = 5e-3 rad: RMS of theta - r over 4-5 s (law 1 settles in about 3.3 s), the bound
  the paper checks use; ours at 1 ms: 1.5e-3 (law 1) and 1.4e-4 rad (law 2) under Jacobi,
  4.5e-5 and 1.4e-4 rad under Gauss-Seidel.
- SAME_SYSTEM, for hosts whose first step differs from ours (simulate_ssp gives every input 0
  in its first step; the container initialises the controller without its loop inputs), so
  that bit-identity cannot be asked: over 4-5 s, max |theta_host - theta_ours| within twice
  our own max tracking error there (at least 1e-3 rad: 7.0e-3 for law 1, 1e-3 for law 2 under
  Jacobi), and the chattering index of u (total variation per second) within a factor 2 of
  ours: 1e3 N.m/s for law 1 against 3 N.m/s for law 2, so it tells the laws apart where theta
  cannot. The archives' FMU copies start from the archive's parameter values, so both hosts
  run the archive's law although they ignore the SSP parameter bindings.

The one strict xfail is a property of the host, not of the FMUs: simulate_ssp feeds the
controller y = 0 at its first step, a start the paper's law 2 does not recover from.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import other_tools as tools
import pytest

STOP_TIME = 5.0
STEP = tools.STEP
N_STEPS = tools.n_steps(STOP_TIME)
ARCHIVE_OF_LAW = {1: "example1-atsmc.ssp", 2: "example1-cf-atsmc.ssp"}
LAWS = sorted(ARCHIVE_OF_LAW)

SAME_DOUBLES_THETA = 1e-12  # rad
SAME_DOUBLES_U = 1e-9       # N.m
TRACKING = 5e-3             # rad, RMS over WINDOW
WINDOW = (4.0, STOP_TIME)   # s, after law 1's settling
SAME_SYSTEM_FLOOR = 1e-3    # rad
CHATTERING_FACTOR = 2.0

RECORDED = ["plant.theta", "plant.tip_deflection", "controller.u", "controller.e",
            "controller.theta_hat", "reference.r", "reference.dr", "reference.ddr"]

#: FMPy's simulate_ssp sets every connector to 0 for the first step: the controller is then
#: really given y = 0 (not "no input"), 1 rad from the plant's theta0, and the paper's law 2
#: does not recover from that start (docs/hosting.md#fmpy).
ZERO_FIRST_STEP = (
    "simulate_ssp feeds y = 0 at the first step (1 rad off); the paper's law 2 does not recover "
    "from that start (its robust archive does: docs/robustness.md)")
LAWS_UNDER_SIMULATE_SSP = [
    1, pytest.param(2, marks=pytest.mark.xfail(strict=True, reason=ZERO_FIRST_STEP))]


def _max_abs(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


def _in_window(time: np.ndarray) -> np.ndarray:
    return (time >= WINDOW[0] - 1e-9) & (time <= WINDOW[1] + 1e-9)


def _rms_tracking_error(time: np.ndarray, theta: np.ndarray, r: np.ndarray) -> float:
    inside = _in_window(time)
    return float(np.sqrt(np.mean((theta[inside] - r[inside]) ** 2)))


def _chattering(time: np.ndarray, u: np.ndarray) -> float:
    """Total variation of u per second over the window [N.m/s]."""
    inside = _in_window(time)
    return float(np.sum(np.abs(np.diff(u[inside]))) / (WINDOW[1] - WINDOW[0]))


def _assert_same_system(time: np.ndarray, theta: np.ndarray, r: np.ndarray, u: np.ndarray,
                        ours: tools.Trajectories) -> None:
    """The host tracks, stays within our tracking band around our run of the same archive,
    and its torque chatters as ours does (the module docstring's SAME_SYSTEM)."""
    assert _rms_tracking_error(time, theta, r) < TRACKING
    inside = _in_window(time)
    band = max(SAME_SYSTEM_FLOOR, 2.0 * _max_abs(ours["plant.theta"][inside],
                                                 ours["reference.r"][inside]))
    assert _max_abs(theta[inside], ours["plant.theta"][inside]) <= band
    ratio = _chattering(time, u) / _chattering(ours.time, ours["controller.u"])
    assert 1.0 / CHATTERING_FACTOR <= ratio <= CHATTERING_FACTOR


# --------------------------------------------------------------------------------------------
# Our master's runs, computed once
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ours(built: Path, tmp_path_factory: pytest.TempPathFactory):
    cache_dir = tmp_path_factory.mktemp("ssp-cache")
    runs: dict[tuple[int, str], tools.Trajectories] = {}

    def run(law: int, algorithm: str) -> tools.Trajectories:
        if (law, algorithm) not in runs:
            runs[law, algorithm] = tools.run_ours(built / "ssp" / ARCHIVE_OF_LAW[law], STOP_TIME,
                                                  RECORDED, cache_dir, algorithm)
        return runs[law, algorithm]

    return run


def test_our_runs_track_and_the_laws_chatter_apart(ours) -> None:
    """What the comparisons below lean on: both laws track under both schemes, and their
    chattering indices differ by far more than CHATTERING_FACTOR."""
    for law in LAWS:
        for algorithm in ("jacobi", "gauss-seidel"):
            run = ours(law, algorithm)
            assert _rms_tracking_error(run.time, run["plant.theta"], run["reference.r"]) < TRACKING
    law1, law2 = ours(1, "jacobi"), ours(2, "jacobi")
    ratio = _chattering(law1.time, law1["controller.u"]) / _chattering(law2.time, law2["controller.u"])
    assert ratio > 10 * CHATTERING_FACTOR


# --------------------------------------------------------------------------------------------
# FMPy's simulate_fmu: each FMU alone, its inputs from our master's Gauss-Seidel run
# --------------------------------------------------------------------------------------------

def _input_table(run: tools.Trajectories, columns: dict[str, str]) -> np.ndarray:
    """A structured array for simulate_fmu(input=...): FMU input name <- our column."""
    table = np.zeros(len(run.time), dtype=[("time", float)] + [(n, float) for n in columns])
    table["time"] = run.time
    for name, column in columns.items():
        table[name] = run[column]
    return table


def _simulate_fmu(fmu: Path, table: np.ndarray | None, output: list[str],
                  start_values: dict | None = None) -> np.ndarray:
    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmu), stop_time=STOP_TIME, output_interval=STEP, input=table,
                          output=output, start_values=start_values or {})
    assert len(result) == N_STEPS + 1
    assert _max_abs(result["time"], np.arange(N_STEPS + 1) * STEP) <= 1e-12
    return result


@pytest.mark.parametrize("law", LAWS)
def test_fmpy_simulate_fmu_runs_the_plant_as_our_master(built: Path, ours, law: int) -> None:
    """FMPy applies the input at t_k before the step from t_k: the Gauss-Seidel plant input."""
    run = ours(law, "gauss-seidel")
    table = _input_table(run, {"tau": "controller.u"})
    result = _simulate_fmu(built / "fmus" / "FlexibleLinkPlant.fmu", table,
                           ["theta", "tip_deflection"])
    assert _max_abs(result["theta"], run["plant.theta"]) <= SAME_DOUBLES_THETA
    assert _max_abs(result["tip_deflection"], run["plant.tip_deflection"]) <= SAME_DOUBLES_THETA


@pytest.mark.parametrize("law", LAWS)
def test_fmpy_simulate_fmu_runs_the_controller_as_our_master(built: Path, ours, law: int) -> None:
    """The controller's inputs y, r, dr, ddr from our run, law as a start value.

    FMPy samples outputs after each step, before it sets the next inputs, so a feedthrough
    output at t_(k+1) is computed from the inputs of t_k: e there is our e at t_k. theta_hat is
    a state (no feedthrough): its trajectory is the controller's internal history.
    """
    run = ours(law, "gauss-seidel")
    table = _input_table(run, {"y": "plant.theta", "r": "reference.r", "dr": "reference.dr",
                               "ddr": "reference.ddr"})
    result = _simulate_fmu(built / "fmus" / "NesoAtsmcController.fmu", table,
                           ["theta_hat", "e"], start_values={"law": law})
    assert _max_abs(result["theta_hat"], run["controller.theta_hat"]) <= SAME_DOUBLES_U
    assert result["e"][0] == run["controller.e"][0]
    assert _max_abs(result["e"][1:], run["controller.e"][:-1]) <= SAME_DOUBLES_THETA
    assert result["theta_hat"][-1] > result["theta_hat"][0]  # the adaptation ran


def test_fmpy_simulate_fmu_runs_the_reference_as_our_master(built: Path, ours) -> None:
    run = ours(2, "gauss-seidel")
    result = _simulate_fmu(built / "fmus" / "ReferenceGenerator.fmu", None, ["r", "dr", "ddr"])
    for name in ("r", "dr", "ddr"):
        assert _max_abs(result[name], run[f"reference.{name}"]) <= SAME_DOUBLES_THETA
    assert _max_abs(result["r"], np.sin(result["time"])) <= 1e-15


# --------------------------------------------------------------------------------------------
# FMPy's simulate_ssp on a shipped archive (a fixed-step Jacobi loop)
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("law", LAWS_UNDER_SIMULATE_SSP)
def test_fmpy_simulate_ssp_runs_the_archive_system(built: Path, ours, law: int) -> None:
    """simulate_ssp ignores the archive's parameter bindings and starts with every connector
    at 0 (inputs set only after initialisation); its row t holds the values after the step
    from t, i.e. our row t + h (docs/hosting.md#fmpy)."""
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(built / "ssp" / ARCHIVE_OF_LAW[law]), stop_time=STOP_TIME,
                          step_size=STEP)
    assert len(result) == N_STEPS
    mine = ours(law, "jacobi")
    shifted = tools.Trajectories(mine.time[1:], {v: mine[v][1:] for v in RECORDED})
    _assert_same_system(shifted.time, result["plant.theta"], result["reference.r"],
                        result["controller.u"], shifted)


def test_fmpy_simulate_ssp_runs_the_robust_law_2_archive_from_its_zero_first_step(built: Path) -> None:
    """The robust variant of law 2 (measured torque, projected gain: docs/robustness.md)
    recovers from simulate_ssp's y = 0 first step that the paper's law 2 does not: measured
    RMS e over 4-5 s 7.8e-4 rad, inside the TRACKING bound."""
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(built / "ssp" / "example1-cf-atsmc-robust.ssp"), stop_time=STOP_TIME,
                          step_size=STEP)
    assert _rms_tracking_error(result["time"], result["plant.theta"], result["reference.r"]) < TRACKING


# --------------------------------------------------------------------------------------------
# The FMU Manipulation Toolbox
# --------------------------------------------------------------------------------------------

def _toolbox_program(name: str) -> str:
    program = shutil.which(name) or str(Path(sys.executable).parent / name)
    if not os.access(program, os.X_OK):
        pytest.skip(f"{name} (pip install fmu-manipulation-toolbox) is not installed")
    return program


def _fmus_to_check(built: Path, folder: Path) -> dict[str, Path]:
    """The built FMUs and the copies inside two archives, one file per distinct content."""
    import hashlib
    import zipfile

    found = {f"fmus/{p.name}": p for p in sorted((built / "fmus").glob("*.fmu"))}
    for archive in ("example1-cf-atsmc.ssp", "example2-atsmc.ssp"):
        with zipfile.ZipFile(built / "ssp" / archive) as zf:
            for member in zf.namelist():
                if member.endswith(".fmu"):
                    path = folder / archive / member
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_bytes(zf.read(member))
                    found[f"{archive}!/{member}"] = path
    distinct: dict[str, Path] = {}
    seen = set()
    for label, path in found.items():
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest not in seen:
            seen.add(digest)
            distinct[label] = path
    return distinct


@pytest.mark.slow
def test_fmutool_checks_every_fmu(built: Path, tmp_path: Path) -> None:
    fmutool = _toolbox_program("fmutool")
    fmus = _fmus_to_check(built, tmp_path)
    assert len(fmus) >= 3
    for label, fmu in fmus.items():
        done = subprocess.run([fmutool, "-input", str(fmu), "-check"], capture_output=True,
                              text=True, cwd=tmp_path, timeout=120)
        report = done.stdout + done.stderr
        assert done.returncode == 0, f"{label}: {report[-2000:]}"
        assert "This FMU seems to be compliant with FMI-2.0" in report, f"{label}: {report}"
        assert "No semantic error against the FMI-2 standard" in report, f"{label}: {report}"
        assert not re.search(r"^(ERROR|FATAL)", report, re.MULTILINE), f"{label}: {report}"


@pytest.fixture(scope="module")
def containers(built: Path, tmp_path_factory: pytest.TempPathFactory):
    """fmucontainer of each archive, built once (with the connected signals exposed)."""
    fmucontainer = _toolbox_program("fmucontainer")
    made: dict[int, Path] = {}

    def build(law: int) -> Path:
        if law not in made:
            folder = tmp_path_factory.mktemp(f"container-law{law}")
            archive = ARCHIVE_OF_LAW[law]
            shutil.copy(built / "ssp" / archive, folder / archive)
            done = subprocess.run([fmucontainer, "-container", f"{archive}:{STEP}",
                                   "-fmu-directory", str(folder), "-auto-local"],
                                  capture_output=True, text=True, cwd=folder, timeout=300)
            container = folder / archive.replace(".ssp", ".fmu")
            assert done.returncode == 0 and container.is_file(), done.stdout + done.stderr
            made[law] = container
        return made[law]

    return build


def test_fmucontainer_builds_a_container_that_fmpy_runs(containers) -> None:
    """The container loads in FMPy and runs to the end with the loop closed inside."""
    result = _simulate_fmu(containers(2), None, ["flexiblelinkplant.theta",
                                                 "referencegenerator.r", "nesoatsmccontroller.u"])
    assert result["flexiblelinkplant.theta"][0] == 1.0       # Example 1's theta0
    assert _max_abs(result["referencegenerator.r"], np.sin(result["time"])) <= 1e-12
    assert np.all(np.isfinite(result["nesoatsmccontroller.u"]))


@pytest.mark.parametrize("law", LAWS)
def test_fmucontainer_of_an_archive_runs_its_system(containers, ours, law: int) -> None:
    result = _simulate_fmu(containers(law), None, ["flexiblelinkplant.theta",
                                                   "referencegenerator.r", "nesoatsmccontroller.u"])
    _assert_same_system(result["time"], result["flexiblelinkplant.theta"],
                        result["referencegenerator.r"], result["nesoatsmccontroller.u"],
                        ours(law, "jacobi"))


# --------------------------------------------------------------------------------------------
# A C host: tests/helpers/fmi_c_host.c, compiled by the c_host fixture (tests/conftest.py)
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def unzipped(built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[str]]:
    """Per FMU: [shared library, resources URI, GUID] and the value references by name."""
    from fmpy import extract, read_model_description

    fmus = {}
    for name in ("ReferenceGenerator", "NesoAtsmcController", "FlexibleLinkPlant"):
        fmu = built / "fmus" / f"{name}.fmu"
        md = read_model_description(str(fmu))
        folder = Path(extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp(name))))
        library = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
        fmus[name] = {"head": [str(library), (folder / "resources").as_uri(), md.guid],
                      "vr": {v.name: str(v.valueReference) for v in md.modelVariables}}
    return fmus


def _run_c_host(program: Path, fmus: dict, law: int, n_steps: int, inputs_in_init: bool,
                preload: str | None) -> subprocess.CompletedProcess:
    ref, ctrl, plant = (fmus[n] for n in ("ReferenceGenerator", "NesoAtsmcController",
                                          "FlexibleLinkPlant"))
    command = [str(program), repr(STEP), str(n_steps), str(law), str(int(inputs_in_init)),
               *ref["head"], *(ref["vr"][n] for n in ("r", "dr", "ddr")),
               *ctrl["head"], *(ctrl["vr"][n] for n in ("y", "r", "dr", "ddr", "u", "law")),
               *plant["head"], plant["vr"]["theta"], plant["vr"]["tau"]]
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    if preload:
        env["LD_PRELOAD"] = preload
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)


def _c_host_rows(done: subprocess.CompletedProcess) -> np.ndarray:
    assert done.returncode == 0, f"exit status {done.returncode}: {done.stderr[-2000:]}"
    return np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])


def _assert_c_host_equals_ours(rows: np.ndarray, mine: tools.Trajectories) -> None:
    n = len(rows)
    assert _max_abs(rows[:, 0], mine.time[:n]) == 0.0
    assert _max_abs(rows[:, 1], mine["plant.theta"][:n]) <= SAME_DOUBLES_THETA
    assert _max_abs(rows[:, 2], mine["controller.u"][:n]) <= SAME_DOUBLES_U


@pytest.mark.parametrize("law", LAWS)
def test_c_host_gauss_seidel_equals_our_master(c_host: Path, unzipped: dict, ours,
                                               law: int) -> None:
    done = _run_c_host(c_host, unzipped, law, N_STEPS, True, tools.libpython())
    rows = _c_host_rows(done)
    assert len(rows) == N_STEPS + 1
    _assert_c_host_equals_ours(rows, ours(law, "gauss-seidel"))


def test_c_host_needs_libpython_preloaded(c_host: Path, unzipped: dict) -> None:
    done = _run_c_host(c_host, unzipped, 2, 1, True, None)
    assert done.returncode != 0
    assert "undefined symbol" in done.stderr and "_Py" in done.stderr, done.stderr


def _libpythons() -> dict[str, str]:
    """Shared libpythons of the runtimes found next to ours (pyenv-style) and the system's,
    by version (the FMUs run in Python 3.7 and later: docs/hosting.md)."""
    root = Path(sysconfig.get_config_var("LIBDIR")).parents[1]
    candidates = [*root.glob("*/lib/libpython3.*.so"),
                  *Path("/usr/lib").glob("*-linux-gnu/libpython3.*.so.1.0"),
                  *Path("/usr/local/lib").glob("libpython3.*.so")]
    found: dict[str, str] = {}
    for path in sorted(candidates):
        match = re.match(r"libpython3\.(\d+)", path.name)
        if match and int(match.group(1)) >= 8:
            found.setdefault(f"3.{match.group(1)}@{path.parent}", str(path))
    return found


@pytest.mark.parametrize("libpython", [pytest.param(path, id=version) for version, path
                                       in sorted(_libpythons().items())]
                         or [pytest.param(tools.libpython(), id="this-python")])
def test_c_host_runs_the_fmus_in_other_python_runtimes(c_host: Path, unzipped: dict, ours,
                                                       libpython: str) -> None:
    """The FMUs' binary does not link libpython: the preloaded one runs the model (std lib)."""
    n_steps = 1000
    rows = _c_host_rows(_run_c_host(c_host, unzipped, 2, n_steps, True, libpython))
    assert len(rows) == n_steps + 1
    _assert_c_host_equals_ours(rows, ours(2, "gauss-seidel"))


# --------------------------------------------------------------------------------------------
# A host that sets inputs only after fmi2ExitInitializationMode (allowed by FMI 2.0)
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("law", LAWS)
def test_host_setting_inputs_after_initialisation_equals_our_master(
        c_host: Path, unzipped: dict, ours, law: int) -> None:
    """The same C host and exchange, but y, r, dr, ddr and tau reach the FMUs only before the
    first doStep: a compliant host doing the least FMI 2.0 asks gets our master's system."""
    rows = _c_host_rows(_run_c_host(c_host, unzipped, law, N_STEPS, False, tools.libpython()))
    assert len(rows) == N_STEPS + 1
    _assert_c_host_equals_ours(rows, ours(law, "gauss-seidel"))
