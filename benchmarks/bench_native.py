"""Wall time per macro step: the native (C) FMUs against the pythonfmu FMUs, in our master and
in libcosim, on the same archive.

Example 1 with the chattering-free law (``example1-cf-atsmc.ssp`` and its native twin
``ssp/native/example1-cf-atsmc.ssp``; law 1 diverges under libcosim's Jacobi scheme at 1 ms),
1 ms over 20 s, interleaved round by round, medians (the variants of bench_master.py):

- ``master_{gs,jacobi}_{pythonfmu,native}``: orchestrator.master.Master, recording every
  output at every step;
- ``libcosim_{pythonfmu,native}``: libcosim's fixed-step algorithm, recording the outputs;
- ``floor_{pythonfmu,native}``: only the 8 FMI calls of a Jacobi step (3 doStep, 3 getReal,
  2 setReal) and the value copies, in a bare Python loop through pre-bound ctypes functions:
  the least any Python master on FMPy spends on these FMUs (what is left of the native master
  step is the master's own Python work);
- ``pure``: the pure Python modules in a plain loop (no FMI): the floor of the Python models;
- ``c_loop_native``: the same Jacobi calls from a C program (compiled here) on the native FMUs:
  the floor of a compiled stepping core, i.e. what the FMUs themselves cost.

Usage: python benchmarks/bench_native.py [--build build] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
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
    from orchestrator.slave import FmuCache, Slave
    from orchestrator.ssp import read_system

    system = read_system(archive)
    cache = FmuCache()

    def start() -> list:
        slaves = []
        for name, inputs, outputs in LOOP:
            slave = Slave(system.components[name], cache)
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
        steps = [(s._step_call, s._step_time, s._step_size) for s in slaves]
        gets = [s._get_call for s in slaves]
        sets = [controller._set_call, plant._set_call]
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

    from orchestrator.native_build import c_compiler, fmi_headers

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


def run(build: Path, rounds: int = 5) -> dict:
    """Median wall time per macro step [us] of each variant, and the speed-ups."""
    archives = {"pythonfmu": build / "ssp" / ARCHIVE, "native": build / "ssp" / "native" / ARCHIVE}
    if not archives["native"].exists():
        raise SystemExit(f"{archives['native']} not found: build with a C compiler first")
    variants = {}
    for kind, archive in archives.items():
        variants[f"master_gs_{kind}"] = _master(archive, "gauss-seidel")
        variants[f"master_jacobi_{kind}"] = _master(archive, "jacobi")
        variants[f"libcosim_{kind}"] = _libcosim(archive)
        variants[f"floor_{kind}"] = _floor(archive)
    variants["pure"] = _pure()
    with tempfile.TemporaryDirectory() as tmp:
        c_loop = _c_loop(build, Path(tmp))
        if c_loop is not None:
            variants["c_loop_native"] = c_loop[0]
        median, samples = interleaved(variants, rounds, STEPS)
    if c_loop is not None:  # the program's own clock, without its start-up
        median["c_loop_native"] = statistics.median(c_loop[1])
        samples["c_loop_native"] = c_loop[1]
    ratios = {
        "master_gs_speedup": median["master_gs_pythonfmu"] / median["master_gs_native"],
        "master_jacobi_speedup": median["master_jacobi_pythonfmu"] / median["master_jacobi_native"],
        "libcosim_speedup": median["libcosim_pythonfmu"] / median["libcosim_native"],
        "master_jacobi_native_over_libcosim_native":
            median["master_jacobi_native"] / median["libcosim_native"],
    }
    return {"archive": ARCHIVE, "us_per_step": median, "samples": samples, "ratios": ratios}


def report(result: dict) -> str:
    us, ratios = result["us_per_step"], result["ratios"]
    rows = [
        f"| {result['archive']}, 20 s at 1 ms | pythonfmu FMUs, us | native FMUs, us | speed-up |",
        "|---|---|---|---|",
    ]
    for label, key, ratio in (("our master, Gauss-Seidel", "master_gs", "master_gs_speedup"),
                              ("our master, Jacobi", "master_jacobi", "master_jacobi_speedup"),
                              ("libcosim (fixed step)", "libcosim", "libcosim_speedup")):
        rows.append(f"| {label} | {us[key + '_pythonfmu']:.1f} | {us[key + '_native']:.1f} | "
                    f"{ratios[ratio]:.1f} |")
    rows.append(f"| floor: the 8 FMI calls of a Jacobi step, bare loop | {us['floor_pythonfmu']:.1f} | "
                f"{us['floor_native']:.1f} | {us['floor_pythonfmu'] / us['floor_native']:.1f} |")
    if "c_loop_native" in us:
        rows.append(f"| the same calls from a C program | | {us['c_loop_native']:.2f} | |")
    rows += ["", f"pure Python modules in a loop (no FMI): {us['pure']:.1f} us per step",
             "our master (Jacobi) / libcosim on the native archive: "
             f"{ratios['master_jacobi_native_over_libcosim_native']:.2f}"]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    result = run(Path(args.build), args.rounds)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "native.json").write_text(json.dumps(result, indent=2))
    print(report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
