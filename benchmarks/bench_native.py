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
- ``pure``: the pure Python modules in a plain loop (no FMI): the floor of the Python models.

Usage: python benchmarks/bench_native.py [--build build] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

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
    median, samples = interleaved(variants, rounds, STEPS)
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
