"""The built .ssp archives in other FMI tools: libcosim, ecos (ecospy) and the ecos program.

Three checks:

1. every archive of ``flexcosim build`` is valid SSP 1.0 (FMPy's schemas) and carries the OSP
   step annotation libcosim reads, with one parameter-set name, "default";
2. the same scenario run by our master (algorithm="jacobi"), by libcosim (step from the
   annotation) and by ecospy (init(parameter_set="default")) gives the same plant.theta and
   controller.u trajectories, and each tool really applied the archive's parameters;
3. the ecos command-line program, a C++ host in its own process with libpython preloaded,
   writes a CSV that matches our master.

Tolerances (measured on this machine, stop times as in ``ARCHIVES``):

    |theta_tool - theta_ours| <= THETA_TOL = 1e-11 rad   measured: libcosim 1.0e-14, ecos 2.6e-13
    |u_tool - u_ours|         <= U_TOL     = 1e-9 N.m    measured: libcosim 4.4e-12, ecos 4.8e-12

The FMU binaries and the Jacobi order are the same; what differs is how each host forms the
communication points t_k: ours t0 + k h, libcosim k * 10^6 ns * 1e-9 (<= 9e-16 s off k h),
ecos a running sum t += h (3.3e-13 s off after 5000 steps). The reference generator turns
that into r = sin t differing by up to 2.6e-13 rad in ecos (measured: the same as its theta
difference), and the high-gain laws (1/(k_d g0), adaptive gains) amplify it to ~1e-12 N.m in
u. The tolerances leave a factor >= 38 over that and stay 7 orders of magnitude below any
real difference. Measured on the same runs: rows shifted by one step differ by 1.0e-3..1.8e-3
rad in theta and 0.5..1.4 N.m in u; ecos with the observer defect below differs by
2.3e-4..0.26 rad and 0.013..6.5 N.m.

Sampling points: libcosim reports what our Jacobi master records (the outputs read after
the step, before the new inputs are set). ecos sets the inputs after the exchange and reads
every output again, so its controller.u at t_k is recomputed from y(t_k): not the torque the
plant got. The u that was exchanged is the plant's input, ecos's ``plant::tau``; that is the
column compared with our controller.u (and ecos's plant.tau_applied at t_k with ours at
t_{k+1}).

ecos's second read is harmless because reading an output never changes what the controller's
doStep computes (FMI 2.0; an earlier version of the controller fed its observer "the u the
host last read", which made ecos's results part from the others' after the first step). The
archives are also run with use_measured_torque = 1, the observer fed the plant's tau_applied.
"""

from __future__ import annotations

import csv
import os
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import other_tools as tools
import pytest
from lxml import etree

from flexcosim.packaging.fmus import (
    archive_variants,
    law_suffixes,
    scenario_variants,
    sensed_archive_names,
    ssp_name,
)

THETA_TOL = 1e-11  # rad
U_TOL = 1e-9       # N.m
#: The ecos program prints values with std::to_string: six decimals, rounded.
CSV_TOL = 0.5e-6 + U_TOL

#: archive -> stop time [s]: the brief's three, and Example 2's PID, whose torque reaches
#: Example 2's lower bound -2.5 N.m (Example 1's is -10.5) within the run.
ARCHIVES = {
    "example1-cf-atsmc.ssp": 5.0,
    "example2-cf-atsmc.ssp": 5.0,
    "example1-ladrc.ssp": 3.0,
    "example2-pid.ssp": 2.0,
}
LAW_OF = {f"example{x}-{suffix}.ssp": law for x in (1, 2) for law, suffix in law_suffixes().items()}
#: Example 2's plant parameters (ssp/example2-plant.ssv), each unlike the FMU's default.
EXAMPLE2_PLANT = {"plant.theta0": 0.5, "plant.dtheta0": 0.5, "plant.tau_max": 2.0,
                  "plant.tau_min": -2.5, "plant.d_cos": 1.0, "plant.d_sin": 3.0}
FMU_DEFAULTS = {"plant.theta0": 1.0, "plant.tau_min": -10.5, "controller.law": 1}

RECORDED = ["plant.theta", "controller.u", "plant.tau_applied"]
ECOS_RECORDED = ["plant.theta", "plant.tau", "controller.u", "plant.tau_applied"]

OSP = "{http://opensimulationplatform.com/SSP/OSPAnnotations}"
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"

def _import_ecospy():
    try:
        import ecospy  # noqa: F401  (loads libecosc.so, which needs libtbb.so.12)
    except ImportError:
        pytest.skip("ecospy is not installed")
    except OSError as error:  # e.g. "libtbb.so.12: cannot open shared object file"
        pytest.skip(f"ecospy cannot load its library ({error}); apt-get install libtbb12")


# --------------------------------------------------------------------------------------------
# Fixtures: runs shared by the tests of this module
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("ssp-cache")


@pytest.fixture(scope="module")
def ours(built: Path, cache_dir: Path):
    """Our master's Jacobi run of an archive, computed once per archive."""
    runs = {}

    def run(name: str, stop_time: float | None = None, archive: Path | None = None):
        key = (name, stop_time, archive)
        if key not in runs:
            path = archive if archive is not None else built / "ssp" / name
            runs[key] = tools.run_ours(path, stop_time or ARCHIVES[name], RECORDED,
                                       cache_dir=cache_dir)
        return runs[key]

    return run


@pytest.fixture(scope="module")
def measured_torque_archives(built: Path, cache_dir: Path,
                             tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each archive of ARCHIVES with controller.use_measured_torque = 1, nothing else changed."""
    from flexcosim.system.ssp import read_system, write_ssp

    folder = tmp_path_factory.mktemp("measured-torque")
    archives = {}
    for name in ARCHIVES:
        system = read_system(built / "ssp" / name, cache_dir=cache_dir)
        system.components["controller"].parameters["use_measured_torque"] = True
        archives[name] = write_ssp(system, folder / name)
    return archives


def _max_abs(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.nanmax(np.abs(a - b)))


# --------------------------------------------------------------------------------------------
# 1. The archives: SSP 1.0, OSP step annotation, one parameter-set name
# --------------------------------------------------------------------------------------------

def test_every_example_and_law_has_an_archive(built: Path) -> None:
    expected = {ssp_name(example, law, robust) for example in (1, 2)
                for law, robust in archive_variants()} | set(sensed_archive_names())
    expected |= {ssp_name(example, law, scenario=scenario) for example in (1, 2)
                 for law, scenario in scenario_variants()}
    assert {p.name for p in (built / "ssp").glob("*.ssp")} == expected


@pytest.mark.parametrize("name", sorted(LAW_OF))
def test_archive_is_valid_ssp_with_the_osp_step(built: Path, name: str) -> None:
    from fmpy.ssp.ssd import read_ssd

    archive = built / "ssp" / name
    description = read_ssd(str(archive), validate=True)  # raises on a schema violation
    assert {e.name for e in description.system.elements} == {"reference", "controller", "plant"}
    with zipfile.ZipFile(archive) as zf:
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
        sets = [etree.fromstring(zf.read(n)) for n in zf.namelist() if n.endswith(".ssv")]
    algorithm = ssd.findall(f"./{{*}}DefaultExperiment/{{*}}Annotations/{{*}}Annotation"
                            f"[@type='com.opensimulationplatform']/{OSP}Algorithm/"
                            f"{OSP}FixedStepAlgorithm")
    assert len(algorithm) == 1 and algorithm[0].get("baseStepSize") == "0.001"
    sets += ssd.findall(f".//{SSV}ParameterSet")
    assert len(sets) >= 3 and {s.get("name") for s in sets} == {tools.PARAMETER_SET}
    laws = [p for s in sets for p in s.iter(f"{SSV}Parameter") if p.get("name") == "law"]
    assert [p[0].get("value") for p in laws] == [str(LAW_OF[name])]


# --------------------------------------------------------------------------------------------
# 2. The same scenario in our master, libcosim and ecospy
# --------------------------------------------------------------------------------------------

def _check_parameters(name: str, values: dict[str, float]) -> None:
    """Parameter values read back from a tool's FMU instances."""
    assert values["controller.law"] == LAW_OF[name]
    if name.startswith("example2"):
        for reference, value in EXAMPLE2_PLANT.items():
            if reference in values:
                assert values[reference] == value, reference


def _check_trajectories_show_the_scenario(name: str, theta: np.ndarray,
                                          tau_applied: np.ndarray) -> None:
    """theta(0) (or theta(h) where the tool gives no row 0) and the saturation bounds."""
    theta0 = 0.5 if name.startswith("example2") else 1.0
    if np.isnan(theta[0]):
        assert theta[1] == pytest.approx(theta0 + 1e-3 * theta0, abs=1e-4)  # dtheta0 = theta0
    else:
        assert theta[0] == theta0
    low, high = (-2.5, 2.0) if name.startswith("example2") else (-10.5, 10.0)
    assert np.nanmin(tau_applied) >= low and np.nanmax(tau_applied) <= high
    if name == "example2-pid.ssp":  # u starts at -13.5 N.m: the -2.5 bound is what shows
        assert np.nanmin(tau_applied) == low


def test_our_runs_show_the_scenarios(ours) -> None:
    for name in ARCHIVES:
        run = ours(name)
        _check_trajectories_show_the_scenario(name, run["plant.theta"], run["plant.tau_applied"])
    # law 2 in the -cf- archive: its u is not law 1's (same example, same start)
    cf = ours("example1-cf-atsmc.ssp")["controller.u"][:501]
    atsmc = ours("example1-atsmc.ssp", 0.5)["controller.u"]
    assert _max_abs(cf, atsmc) > 1.0
    assert cf[0] == 0.0 and atsmc[0] < -1.0  # law 2 starts from cf_u0 = 0, law 1 does not


@pytest.mark.parametrize("name", list(ARCHIVES))
def test_libcosim_agrees_with_our_master(built: Path, ours, name: str) -> None:
    pytest.importorskip("libcosimpy")
    stop_time = ARCHIVES[name]
    parameters = ["controller.law", *EXAMPLE2_PLANT]
    theirs = tools.run_libcosim(built / "ssp" / name, stop_time, RECORDED, parameters)
    # no step was given: the 1 ms came from the OSP annotation
    n = tools.n_steps(stop_time)
    assert np.array_equal(theirs.info["times_ns"], np.arange(1, n + 1) * tools.STEP_NS)
    _check_parameters(name, theirs.info["parameters"])
    _check_trajectories_show_the_scenario(name, theirs["plant.theta"], theirs["plant.tau_applied"])
    mine = ours(name)
    assert np.isnan(theirs["plant.theta"][0])  # the helper reads libcosim only after each step
    assert _max_abs(theirs["plant.theta"], mine["plant.theta"]) <= THETA_TOL
    assert _max_abs(theirs["controller.u"], mine["controller.u"]) <= U_TOL
    assert _max_abs(theirs["plant.tau_applied"], mine["plant.tau_applied"]) <= U_TOL


#: Law 1 (ATSMC) where the scheme allows it (Jacobi at 1 ms: docs/hosting.md#step-size-limits).
#: It switches by about 2 (theta_hat + K) / (lambda g0) N.m at every sign change of s, which
#: amplifies the hosts' ~1e-15 s differences in t_k: measured u 5.6e-9 (libcosim) and 1.2e-9
#: N.m (ecospy), theta 2.5e-12 and 7.2e-13 rad. LAW1_U_TOL keeps a factor 18 over that and
#: stays far below one switching step, so a single differing sign of s would fail it.
LAW1_ARCHIVE = "example1-atsmc.ssp"
LAW1_STOP_TIME = 5.0
LAW1_U_TOL = 1e-7  # N.m


def test_libcosim_agrees_with_our_master_on_law_1(built: Path, ours) -> None:
    pytest.importorskip("libcosimpy")
    theirs = tools.run_libcosim(built / "ssp" / LAW1_ARCHIVE, LAW1_STOP_TIME, RECORDED,
                                ["controller.law"])
    assert theirs.info["parameters"]["controller.law"] == 1
    mine = ours(LAW1_ARCHIVE, LAW1_STOP_TIME)
    assert _max_abs(theirs["plant.theta"], mine["plant.theta"]) <= THETA_TOL
    assert _max_abs(theirs["controller.u"], mine["controller.u"]) <= LAW1_U_TOL


def test_ecospy_agrees_with_our_master_on_law_1(built: Path, ours) -> None:
    _import_ecospy()
    theirs = tools.run_ecospy(built / "ssp" / LAW1_ARCHIVE, LAW1_STOP_TIME, ECOS_RECORDED,
                              integers=["controller.law"])
    assert theirs.info["parameters"]["controller.law"] == 1
    mine = ours(LAW1_ARCHIVE, LAW1_STOP_TIME)
    assert _max_abs(theirs["plant.theta"], mine["plant.theta"]) <= THETA_TOL
    assert _max_abs(theirs["plant.tau"], mine["controller.u"]) <= LAW1_U_TOL


def _compare_ecos(theirs: tools.Trajectories, mine: tools.Trajectories) -> None:
    assert _max_abs(theirs["plant.theta"], mine["plant.theta"]) <= THETA_TOL
    # the exchanged u is the plant's input; ecos's own controller.u is re-read after the
    # exchange (module docstring), and so is plant.tau_applied: ours one step later
    assert _max_abs(theirs["plant.tau"], mine["controller.u"]) <= U_TOL
    assert _max_abs(theirs["plant.tau_applied"][:-1], mine["plant.tau_applied"][1:]) <= U_TOL


@pytest.mark.parametrize("name", list(ARCHIVES))
def test_ecospy_applies_the_parameter_set_and_shows_the_scenario(built: Path, name: str) -> None:
    _import_ecospy()
    stop_time = min(ARCHIVES[name], 2.0)
    theirs = tools.run_ecospy(built / "ssp" / name, stop_time, ECOS_RECORDED,
                              integers=["controller.law"], reals=list(EXAMPLE2_PLANT))
    _check_parameters(name, theirs.info["parameters"])
    _check_trajectories_show_the_scenario(name, theirs["plant.theta"], theirs["plant.tau_applied"])
    assert theirs.info["final_time"] == pytest.approx(stop_time, abs=1e-12)


def test_ecospy_without_the_parameter_set_runs_the_archive_values(built: Path) -> None:
    """Without the set's name (or with another one) ecos's init() applies no binding; the
    archive's FMU copies start from the archive's values, so it still runs the archive's
    system (Example 2's plant and law 2 here, not the FMU defaults;
    docs/hosting.md#ecos-ecospy-and-the-ecos-program)."""
    _import_ecospy()
    from ecospy import EcosSimulation

    for parameter_set in (None, "Default"):
        simulation = EcosSimulation(ssp_path=str(built / "ssp" / "example2-cf-atsmc.ssp"),
                                    step_size=tools.STEP)
        try:
            assert simulation.init(parameter_set=parameter_set)  # no error either way
            assert simulation.get_real("plant::theta0") == EXAMPLE2_PLANT["plant.theta0"]
            assert simulation.get_real("plant::tau_min") == EXAMPLE2_PLANT["plant.tau_min"]
            assert simulation.get_integer("controller::law") == 2
            assert FMU_DEFAULTS["controller.law"] != 2
            simulation.terminate()
        finally:
            simulation.free()


@pytest.mark.parametrize("name", ["example1-cf-atsmc.ssp", "example2-cf-atsmc.ssp"])
def test_ecospy_runs_the_fmi3_archive_as_the_fmi2_one(built: Path, name: str) -> None:
    """ecos loads FMI 3.0 FMUs: the FMI 3.0 twin of a native archive gives the FMI 2.0 one's
    trajectories to the bit in it (docs/hosting.md, "FMI 3.0"; the law it cannot show or
    set, an FMI 3.0 Enumeration, is the archive's own)."""
    _import_ecospy()
    fmi2, fmi3 = built / "ssp" / "native" / name, built / "ssp" / "native" / "fmi3" / name
    if not fmi3.is_file():
        pytest.skip("no FMI 3.0 build: the build found no C compiler")
    first = tools.run_ecospy(fmi2, 1.0, ECOS_RECORDED)
    second = tools.run_ecospy(fmi3, 1.0, ECOS_RECORDED)
    for variable in ECOS_RECORDED:
        assert np.array_equal(first[variable], second[variable]), variable
    assert np.ptp(first["plant.theta"]) > 0.1  # the loop moved: a real comparison


@pytest.mark.parametrize("name", list(ARCHIVES))
def test_ecospy_agrees_with_our_master(built: Path, ours, name: str) -> None:
    _import_ecospy()
    theirs = tools.run_ecospy(built / "ssp" / name, ARCHIVES[name], ECOS_RECORDED)
    _compare_ecos(theirs, ours(name))


@pytest.mark.parametrize("name", list(ARCHIVES))
def test_ecospy_agrees_with_our_master_when_the_observer_uses_the_measured_torque(
        ours, measured_torque_archives: dict[str, Path], name: str) -> None:
    _import_ecospy()
    archive = measured_torque_archives[name]
    mine = ours(name, archive=archive)
    theirs = tools.run_ecospy(archive, ARCHIVES[name], ECOS_RECORDED)
    _compare_ecos(theirs, mine)
    # ecos's own controller.u: recomputed from the new inputs, visibly not the exchanged u
    assert _max_abs(theirs["controller.u"], mine["controller.u"]) > 1e-3


# --------------------------------------------------------------------------------------------
# 3. A non-Python host: the ecos program in its own process
# --------------------------------------------------------------------------------------------

def _run_ecos_program(archive: Path, stop_time: float, folder: Path,
                      preload: bool = True) -> subprocess.CompletedProcess:
    program = tools.ecos_program()
    if program is None:
        pytest.skip("the ecos program (ecospy's Scripts/ecos) is not installed")
    executable = tools.executable_copy(program, folder / "bin")
    config = tools.write_ecos_csv_config(folder / "csv-config.xml", ECOS_RECORDED)
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)
    if preload:
        env["LD_PRELOAD"] = tools.libpython()
    # ecos steps while t + h <= stopTime with t a running sum: stopTime = T exactly may stop
    # one step short (measured at T = 0.1 s: 99 steps); T + h/2 gives exactly T/h steps.
    command = [str(executable), "simulate", "--path", str(archive),
               "--stopTime", repr(stop_time + tools.STEP / 2), "--stepSize", repr(tools.STEP),
               "--parameterSet", tools.PARAMETER_SET, "--csvConfig", str(config), "-l", "warn"]
    return subprocess.run(command, cwd=folder, env=env, capture_output=True, text=True,
                          timeout=120)


def test_ecos_program_writes_the_same_trajectories(tmp_path: Path, ours,
                                                   measured_torque_archives: dict[str, Path]) -> None:
    """The ecos command line (C++, its own process) against our master, through its CSV.

    Run on the use_measured_torque = 1 archive: on the built one ecos's observer defect
    (module docstring) would part the trajectories whatever the host.
    """
    _import_ecospy()
    name, stop_time = "example1-cf-atsmc.ssp", 2.0
    archive = measured_torque_archives[name]
    done = _run_ecos_program(archive, stop_time, tmp_path)
    assert done.returncode == 0, f"ecos exit status {done.returncode}: {done.stderr[-2000:]}"
    csv = tmp_path / f"{archive.stem}.csv"  # ecos writes <archive stem>.csv in its cwd
    data = tools.read_ecos_csv(csv)
    n = tools.n_steps(stop_time)
    assert np.array_equal(data["iterations"], np.arange(n + 1))
    assert _max_abs(data["time"], np.arange(n + 1) * tools.STEP) <= 1e-9
    mine = ours(name, stop_time, archive=archive)
    assert data["plant.theta"][0] == 1.0
    assert _max_abs(data["plant.theta"], mine["plant.theta"]) <= CSV_TOL
    assert _max_abs(data["plant.tau"], mine["controller.u"]) <= CSV_TOL
    assert _max_abs(data["plant.tau_applied"][:-1], mine["plant.tau_applied"][1:]) <= CSV_TOL


def test_libcosim_file_observer_writes_a_t0_row_per_component_as_ours(built: Path,
                                                                       tmp_path: Path) -> None:
    """docs/hosting.md#libcosim-open-simulation-platform: the file observer of its example
    writes one CSV per component whose first row is t = 0 (the values after its
    initialisation), then one per step; every row is our Jacobi run's at the files' six
    significant digits (rounding: 5e-6 of each value; 6e-6 leaves the runs' own 1e-14)."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    archive, stop_time = built / "ssp" / "example1-cf-atsmc.ssp", 0.1
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive))
    execution.add_observer(CosimObserver.create_to_dir(str(tmp_path)))
    assert execution.simulate_until(round(stop_time * 1e9))
    del execution                                      # closes the files
    variables = {"plant": ["theta", "tau", "tau_applied"], "controller": ["u", "y", "x1_hat"],
                 "reference": ["r", "dr"]}
    mine = tools.run_ours(archive, stop_time, [f"{c}.{v}" for c, vs in variables.items() for v in vs])
    for component, names in variables.items():
        [path] = list(tmp_path.glob(f"{component}_*[0-9].csv"))
        theirs = np.genfromtxt(path, delimiter=",", names=True)
        assert theirs["Time"][0] == 0.0 and theirs["StepCount"][0] == 0, path.name
        assert np.allclose(theirs["Time"], mine.time, rtol=0, atol=1e-12)
        for name in names:
            assert np.allclose(theirs[name], mine[f"{component}.{name}"], rtol=6e-6, atol=1e-12), name


def test_ecospy_csv_of_the_fmi3_archive_shares_every_column_but_its_own(built: Path,
                                                                      tmp_path: Path) -> None:
    """docs/hosting.md#fmi-30: ecospy's CSV writer, 2 s of example1-cf-atsmc.ssp: the FMI 2.0
    native archive gives 121 columns, its FMI 3.0 twin 118 -- without the six Enumerations
    (ecos skips them) and with each FMU's FMI 3.0 ``time`` -- and the 115 they share are the
    same in every one of the 2001 rows (ecos's six decimals)."""
    _import_ecospy()
    from ecospy import EcosSimulation

    tables = {}
    for kind, folder in (("fmi2", "native"), ("fmi3", "native/fmi3")):
        simulation = EcosSimulation(ssp_path=str(built / "ssp" / folder / "example1-cf-atsmc.ssp"),
                                    step_size=1e-3)
        try:
            simulation.add_csv_writer(str(tmp_path / f"{kind}.csv"))
            assert simulation.init(parameter_set="default")
            simulation.step(2000)
            simulation.terminate()
        finally:
            simulation.free()
        with (tmp_path / f"{kind}.csv").open() as stream:
            rows = [[cell.strip() for cell in row] for row in csv.reader(stream)]
        tables[kind] = {name: [row[i] for row in rows[1:]] for i, name in enumerate(rows[0])}
    fmi2, fmi3 = tables["fmi2"], tables["fmi3"]
    assert (len(fmi2), len(fmi3)) == (121, 118)
    enumerations = {"plant::integrator", "controller::law", "controller::observer",
                    "controller::obs_discretization", "controller::reading", "reference::shape"}
    assert {name.split("[")[0] for name in set(fmi2) - set(fmi3)} == enumerations
    assert set(fmi3) - set(fmi2) == {f"{c}::time[REAL]" for c in ("plant", "controller", "reference")}
    shared = set(fmi2) & set(fmi3)
    assert len(shared) == 115 and all(len(fmi2[name]) == 2001 for name in shared)
    assert [name for name in shared if fmi2[name] != fmi3[name]] == []
