"""Wall time per macro step: native (C) FMUs against pythonfmu FMUs, our master's Python loop
against its compiled stepping core, and libcosim, on the same archives in one run.

Example 1 with the chattering-free law (``example1-cf-atsmc.ssp`` and its native twin
``ssp/native/example1-cf-atsmc.ssp``; law 1 diverges under libcosim's Jacobi scheme at 1 ms),
1 ms over 20 s, whole runs (set-up included), interleaved round by round, medians:

- ``master_{jacobi,gs}_{python,compiled}_{pythonfmu,native}``: flexcosim.master.execution.Master,
  recording every output at every step, with the Python loop or the compiled core;
- ``libcosim_{pythonfmu,native}``: libcosim's fixed-step algorithm, recording the outputs;
- ``floor_{pythonfmu,native}``: only the 8 FMI calls of a Jacobi step (3 doStep, 3 getReal,
  2 setReal) and the value copies, in a bare Python loop through pre-bound ctypes functions;
- ``pure``: the pure Python modules in a plain loop (no FMI): the floor of the Python models;
- ``c_loop_native``: the same Jacobi calls from a C program (compiled here) on the native FMUs:
  what the FMUs themselves cost, the floor of any compiled host;
- ``split_setup_native`` / ``split_one_column_native``: where the compiled core's Jacobi run
  on the native archive spends its time: a run of one macro step (loading, instantiating,
  initialising: the set-up, spread over the 20000 steps), and a whole run recording only theta;
- ``before_{jacobi,gs}`` (with ``--before CHECKOUT``): the master of an older checkout on that
  checkout's own pythonfmu build (CHECKOUT/build), each run in a process of its own that
  times it the same way.

The master variants of one scheme must end on the same bits (checked every round). With
``--studies``: one step-size study and one sweep (bench_study.py's 16-run study; 16 Monte
Carlo samples of the tip mass), each on the pythonfmu and on the native archive, results
checked identical, wall times of the whole runs.

Usage: python benchmarks/bench_native.py [--build build] [--rounds 5] [--before CHECKOUT]
       [--studies]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))  # this checkout's orchestrator

from bench_master import ARCHIVE, STEP, STOP, _libcosim, _master, _pure  # noqa: E402
from timing import interleaved  # noqa: E402

STEPS = round(STOP / STEP)

#: (component, its inputs, its outputs) of the closed loop, and the copies of a Jacobi step
LOOP = (("reference", [], ["r", "dr", "ddr"]),
        ("controller", ["r", "dr", "ddr", "y", "tau_applied"], ["u"]),
        ("plant", ["tau"], ["theta", "tau_applied"]))


def _floor(archive: Path):
    from flexcosim.master.fmu_instance import FmuCache, FmuInstance
    from flexcosim.system.ssp import read_system

    system = read_system(archive)
    cache = FmuCache()

    def start() -> list:
        slaves = []
        for name, inputs, outputs in LOOP:
            slave = FmuInstance(system.components[name], cache)
            slave.prepare(inputs, outputs)
            slave.instantiate(0.0, STOP)
            slave.enter_initialization_mode()
            for parameter, value in system.components[name].parameters.items():
                slave.set_start_value(parameter, value)
            slave.exit_initialization_mode()
            slaves.append(slave)
        return slaves

    def run() -> None:
        slaves = start()
        reference, controller, plant = slaves
        steps = [(s.do_step_call, s.step_start, s.step_length) for s in slaves]
        gets = [s.get_outputs_call for s in slaves]
        sets = [controller.set_inputs_call, plant.set_inputs_call]
        r, u, y = reference.output_values, controller.output_values, plant.output_values
        c_in, p_in = controller.input_values, plant.input_values
        for k in range(STEPS):
            for call in gets:
                if call():
                    raise RuntimeError("fmi2GetReal failed")
            c_in[0], c_in[1], c_in[2], c_in[3], c_in[4] = r[0], r[1], r[2], y[0], y[1]
            p_in[0] = u[0]
            for call in sets:
                if call():
                    raise RuntimeError("fmi2SetReal failed")
            for call, step_time, step_size in steps:
                step_time.value = k * STEP
                step_size.value = STEP
                if call():
                    raise RuntimeError("fmi2DoStep failed")
        for slave in slaves:
            slave.terminate()

    return run


C_LOOP = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2Component c;
    fmi2GetRealTYPE *get;
    fmi2SetRealTYPE *set;
    fmi2DoStepTYPE *step;
} Fmu;

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { fprintf(stderr, "%s\n", m); }

static Fmu load(const char *binary, const char *guid, const char *name, int law_vr) {
    void *lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); exit(1); }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    Fmu f;
    f.c = ((fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate"))(name, fmi2CoSimulation, guid, "",
                                                                 &cb, fmi2False, fmi2False);
    f.get = (fmi2GetRealTYPE *)dlsym(lib, "fmi2GetReal");
    f.set = (fmi2SetRealTYPE *)dlsym(lib, "fmi2SetReal");
    f.step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
    ((fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment"))(f.c, 0, 0.0, 0.0, 0, 0.0);
    ((fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode"))(f.c);
    if (law_vr >= 0) {
        fmi2ValueReference vr = law_vr;
        fmi2Integer law = 2;
        ((fmi2SetIntegerTYPE *)dlsym(lib, "fmi2SetInteger"))(f.c, &vr, 1, &law);
    }
    if (((fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode"))(f.c)) exit(2);
    return f;
}

int main(int argc, char **argv) {
    /* argv: steps, then per FMU (reference, controller, plant): binary guid; then the value
       references: r dr ddr | r dr ddr y tau_applied u law | tau theta tau_applied */
    int steps = atoi(argv[1]);
    fmi2ValueReference v[13];
    for (int i = 0; i < 13; i++) v[i] = (fmi2ValueReference)atoi(argv[8 + i]);
    Fmu ref = load(argv[2], argv[3], "reference", -1);
    Fmu ctl = load(argv[4], argv[5], "controller", (int)v[9]);
    Fmu plant = load(argv[6], argv[7], "plant", -1);
    fmi2ValueReference ref_out[3] = {v[0], v[1], v[2]}, ctl_in[5] = {v[3], v[4], v[5], v[6], v[7]};
    fmi2ValueReference ctl_out[1] = {v[8]}, plant_in[1] = {v[10]}, plant_out[2] = {v[11], v[12]};
    double r[3], u[1], y[2], c_in[5];
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int k = 0; k < steps; k++) {
        double t = k * 1e-3;
        if (ref.get(ref.c, ref_out, 3, r) || ctl.get(ctl.c, ctl_out, 1, u)
            || plant.get(plant.c, plant_out, 2, y)) return 3;
        c_in[0] = r[0]; c_in[1] = r[1]; c_in[2] = r[2]; c_in[3] = y[0]; c_in[4] = y[1];
        if (ctl.set(ctl.c, ctl_in, 5, c_in) || plant.set(plant.c, plant_in, 1, u)) return 4;
        if (ref.step(ref.c, t, 1e-3, 1) || ctl.step(ctl.c, t, 1e-3, 1)
            || plant.step(plant.c, t, 1e-3, 1)) return 5;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.17g %.6f\n", y[0], ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / steps);
    return 0;
}
"""


def _c_loop(build: Path, folder: Path):
    """The Jacobi loop of C_LOOP on the native FMUs; None without a C compiler."""
    import subprocess

    from fmpy import extract, read_model_description

    from flexcosim.c_toolchain import c_compiler, fmi_headers

    compiler = c_compiler()
    if compiler is None:
        return None
    (folder / "loop.c").write_text(C_LOOP)
    program = folder / "loop"
    subprocess.run([compiler, "-std=c99", "-O2", "-D_POSIX_C_SOURCE=200809L", f"-I{fmi_headers()}",
                    str(folder / "loop.c"), "-o", str(program), "-ldl"], check=True)
    arguments = [str(STEPS)]
    refs = {}
    for model in ("ReferenceGenerator", "NesoAtsmcController", "FlexibleLinkPlant"):
        fmu = build / "fmus" / "native" / f"{model}.fmu"
        md = read_model_description(str(fmu))
        unzipped = Path(extract(str(fmu), str(folder / model)))
        arguments += [str(unzipped / "binaries" / "linux64" / f"{model}.so"), md.guid]
        refs[model] = {var.name: var.valueReference for var in md.modelVariables}
    names = [("ReferenceGenerator", ("r", "dr", "ddr")),
             ("NesoAtsmcController", ("r", "dr", "ddr", "y", "tau_applied", "u", "law")),
             ("FlexibleLinkPlant", ("tau", "theta", "tau_applied"))]
    arguments += [str(refs[model][n]) for model, variables in names for n in variables]
    times: list[float] = []

    def run() -> None:
        done = subprocess.run([str(program), *arguments], check=True, capture_output=True, text=True)
        times.append(float(done.stdout.split()[1]))

    return run, times


#: A run of an older checkout's master, timed in its own process (the checkout's orchestrator)
BEFORE_RUN = """
import sys, time
from flexcosim.master.execution import Master
from flexcosim.system.ssp import read_system
system = read_system(sys.argv[1])
start = time.perf_counter()
result = Master(system, algorithm=sys.argv[2]).run(stop_time=float(sys.argv[3]))
wall = time.perf_counter() - start
if result.error:
    raise SystemExit(str(result.error))
print(float(result.data["plant.theta"][-1]).hex(), wall)
"""


def _before(checkout: Path, algorithm: str):
    """The master of ``checkout`` on CHECKOUT/build's archive; its own clock, per step [us]."""
    import subprocess

    archive = checkout / "build" / "ssp" / ARCHIVE
    if not archive.is_file():
        raise SystemExit(f"--before: {archive} not found: build that checkout into CHECKOUT/build")
    times: list[float] = []

    def run() -> float:
        done = subprocess.run([sys.executable, "-c", BEFORE_RUN, str(archive), algorithm, str(STOP)],
                              cwd=checkout, check=True, capture_output=True, text=True)
        theta, wall = done.stdout.split()
        times.append(float(wall) / STEPS * 1e6)
        return float.fromhex(theta)

    return run, times


SCHEMES = {"jacobi": "jacobi", "gs": "gauss-seidel"}
CORES = ("python", "compiled")


def _checked(variant, name: str, ends: dict[str, set]):
    """``variant`` that records the bits of theta at the stop time it returns, by scheme."""
    scheme = name.split("_")[1]

    def run() -> None:
        ends.setdefault(scheme, set()).add(variant())

    return run


def _split(archive: Path, stop: float, record: list[str] | None = None):
    """The compiled core's Jacobi run to ``stop``, recording ``record`` (default: all outputs)."""
    from flexcosim.master.execution import Master
    from flexcosim.system.ssp import read_system

    system = read_system(archive)
    return lambda: Master(system, algorithm="jacobi", core="compiled", record=record).run(stop_time=stop)


def _variants(build: Path, before: Path | None, ends: dict[str, set]) -> tuple[dict, dict]:
    """The timed variants, and those whose time is their own clock's (by name)."""
    from flexcosim.master import compiled_core as core

    archives = {"pythonfmu": build / "ssp" / ARCHIVE, "native": build / "ssp" / "native" / ARCHIVE}
    if not archives["native"].exists():
        raise SystemExit(f"{archives['native']} not found: build with a C compiler first")
    if not core.available():
        raise SystemExit(f"the compiled core is not available: {core.unavailable_reason()}")
    variants, own_clock = {}, {}
    for kind, archive in archives.items():
        for short, scheme in SCHEMES.items():
            for core_name in CORES:
                name = f"master_{short}_{core_name}_{kind}"
                variants[name] = _checked(_master(archive, scheme, core_name), name, ends)
        variants[f"libcosim_{kind}"] = _libcosim(archive)
        variants[f"floor_{kind}"] = _floor(archive)
    variants["pure"] = _pure()
    variants["split_setup_native"] = _split(archives["native"], STEP)
    variants["split_one_column_native"] = _split(archives["native"], STOP, ["plant.theta"])
    if before is not None:
        for short, scheme in SCHEMES.items():
            name = f"before_{short}"
            timed, own_clock[name] = _before(before, scheme)
            variants[name] = _checked(timed, name, ends)
    return variants, own_clock


def _ratios(us: dict[str, float]) -> dict[str, float]:
    ratios = {}
    for short in SCHEMES:
        fastest = us[f"master_{short}_compiled_native"]
        ratios[f"{short}_default_over_fastest"] = us[f"master_{short}_python_pythonfmu"] / fastest
        ratios[f"{short}_fastest_over_libcosim_native"] = fastest / us["libcosim_native"]
        ratios[f"{short}_python_native_over_libcosim_native"] = (
            us[f"master_{short}_python_native"] / us["libcosim_native"])
        if f"before_{short}" in us:
            ratios[f"{short}_before_over_fastest"] = us[f"before_{short}"] / fastest
    return ratios


def run(build: Path, rounds: int = 5, before: Path | None = None) -> dict:
    """Median wall time per macro step [us] of each variant, and the ratios of the goals."""
    ends: dict[str, set] = {}
    variants, own_clock = _variants(build, before, ends)
    with tempfile.TemporaryDirectory() as tmp:
        c_loop = _c_loop(build, Path(tmp))
        if c_loop is not None:
            variants["c_loop_native"], own_clock["c_loop_native"] = c_loop
        median, samples = interleaved(variants, rounds, STEPS)
    for name, times in own_clock.items():  # the process's own clock, without its start-up
        median[name], samples[name] = statistics.median(times), times
    differing = {scheme: sorted(float(x).hex() for x in bits) for scheme, bits in ends.items()
                 if len(bits) != 1}
    if differing:
        raise SystemExit(f"the master variants end on different values of theta: {differing}")
    return {"archive": ARCHIVE, "us_per_step": median, "samples": samples, "ratios": _ratios(median),
            "load_average": os.getloadavg()}


ROWS = (("our master, Jacobi, Python loop", "master_jacobi_python"),
        ("our master, Jacobi, compiled core", "master_jacobi_compiled"),
        ("our master, Gauss-Seidel, Python loop", "master_gs_python"),
        ("our master, Gauss-Seidel, compiled core", "master_gs_compiled"),
        ("libcosim (fixed step)", "libcosim"),
        ("floor: the 8 FMI calls of a Jacobi step, bare Python loop", "floor"))


def report(result: dict) -> str:
    us, ratios = result["us_per_step"], result["ratios"]
    rows = [f"| {result['archive']}, 20 s at 1 ms, us per macro step | pythonfmu FMUs | native FMUs | "
            "pythonfmu / native |", "|---|---|---|---|"]
    for label, key in ROWS:
        python, native = us[key + "_pythonfmu"], us[key + "_native"]
        rows.append(f"| {label} | {python:.1f} | {native:.2f} | {python / native:.1f} |")
    if "c_loop_native" in us:
        rows.append(f"| the same 8 calls from a C program | | {us['c_loop_native']:.2f} | |")
    rows.append(f"| pure Python modules in a loop (no FMI) | {us['pure']:.1f} | | |")
    rows.append(f"| split: the set-up alone (a run of one step) | | {us['split_setup_native']:.2f} | |")
    rows.append("| split: compiled core, Jacobi, recording theta only | | "
                f"{us['split_one_column_native']:.2f} | |")
    for short, label in (("jacobi", "Jacobi"), ("gs", "Gauss-Seidel")):
        if f"before_{short}" in us:
            rows.append(f"| before: {label}, the older checkout's master | {us['before_' + short]:.1f} | | |")
    rows.append("")
    for short, label in (("jacobi", "Jacobi"), ("gs", "Gauss-Seidel")):
        line = (f"{label}: Python loop on pythonfmu / compiled core on native = "
                f"{ratios[short + '_default_over_fastest']:.1f}")
        if short + "_before_over_fastest" in ratios:
            line += f"; before / compiled core on native = {ratios[short + '_before_over_fastest']:.1f}"
        rows.append(line + f"; compiled core on native / libcosim on native = "
                    f"{ratios[short + '_fastest_over_libcosim_native']:.2f} (Python loop: "
                    f"{ratios[short + '_python_native_over_libcosim_native']:.2f})")
    rows.append("load average (1, 5, 15 min) at the end: "
                + ", ".join(f"{x:.1f}" for x in result["load_average"]))
    if "studies" in result:
        rows += ["", studies_report(result["studies"])]
    return "\n".join(rows)


# -- a study and a sweep on both archives ------------------------------------------------------

def _comparable(result) -> list[dict]:
    """The per-run rows without what differs by nature: wall time and key (the archive hash)."""
    return [{k: v for k, v in row.items() if k not in ("wall_time", "key")}
            for row in result.to_json()["runs"]]


def _study_and_sweep(archive: Path, out: Path) -> dict[str, tuple[float, list]]:
    from bench_study import STEPS as STUDY_STEPS
    from bench_study import STOP as STUDY_STOP

    from flexcosim.runs.executor import LocalExecutor
    from flexcosim.studies.step_size import StudyConfig, run_study
    from flexcosim.studies.sweep import SweepConfig, parse_variation, run_sweep

    study = StudyConfig(archive, STUDY_STEPS, ["jacobi", "gauss-seidel"], stop_time=STUDY_STOP,
                        reference_step=STUDY_STEPS[0])
    sweep = SweepConfig(archive, [parse_variation("plant.m_tip=0:0.2")], samples=16,
                        stop_time=STUDY_STOP)
    walls = {}
    for name, runner, config in (("study", run_study, study), ("sweep", run_sweep, sweep)):
        start = time.perf_counter()
        with LocalExecutor(1) as executor:
            result = runner(config, out=out / name, executor=executor)
        walls[name] = (time.perf_counter() - start, _comparable(result))
    return walls


def studies(build: Path, rounds: int = 2) -> dict:
    """Wall time [s] of a 16-run study and a 16-run sweep on 1 worker, pythonfmu and native."""
    archives = {"pythonfmu": build / "ssp" / ARCHIVE, "native": build / "ssp" / "native" / ARCHIVE}
    walls: dict[str, list[float]] = {}
    rows: dict[str, list] = {}
    for _ in range(rounds):
        for kind, archive in archives.items():
            with tempfile.TemporaryDirectory() as tmp:
                for name, (wall, comparable) in _study_and_sweep(archive, Path(tmp)).items():
                    walls.setdefault(f"{name}_{kind}", []).append(wall)
                    rows.setdefault(name, []).append(comparable)
    for name, results in rows.items():
        if any(result != results[0] for result in results):
            raise SystemExit(f"the {name} results differ between the pythonfmu and the native archive")
    return {"wall_s": {k: statistics.median(v) for k, v in walls.items()}, "samples": walls,
            "identical": True}


def studies_report(result: dict) -> str:
    wall = result["wall_s"]
    rows = ["| 1 worker, example1-cf-atsmc.ssp, 10 s | pythonfmu, s | native, s | speed-up |",
            "|---|---|---|---|"]
    for name, label in (("study", "step-size study, 16 runs (Jacobi + Gauss-Seidel x 8 steps 1-10 ms)"),
                        ("sweep", "sweep, 16 Monte Carlo samples of plant.m_tip in [0, 0.2], 1 ms")):
        python, native = wall[f"{name}_pythonfmu"], wall[f"{name}_native"]
        rows.append(f"| {label} | {python:.2f} | {native:.2f} | {python / native:.1f} |")
    return "\n".join([*rows, "", "results identical (every run's row but its wall time and key)"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--before", type=Path, metavar="CHECKOUT",
                        help="also time the master of an older checkout, built into CHECKOUT/build")
    parser.add_argument("--studies", action="store_true",
                        help="also a study and a sweep on the pythonfmu and on the native archive")
    args = parser.parse_args(argv)
    result = run(Path(args.build), args.rounds, args.before)
    if args.studies:
        result["studies"] = studies(Path(args.build))
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "native.json").write_text(json.dumps(result, indent=2))
    print(report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
