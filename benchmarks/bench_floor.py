"""The cost of the master itself: three no-op pythonfmu FMUs in a chain, per macro step.

With FMUs that do nothing (benchmarks/null_slave_fmu.py: one input, one output, a doStep
that returns at once), what is left of a co-simulation step is the master: the 8 FMI calls
of a Jacobi step (3 doStep, 3 getReal, 2 setReal) and the value copies. Measured side by side
in one process, interleaved, medians, 10000 steps of 1 ms:

- ``master``: flexcosim.master.execution.Master, Jacobi, recording one output, Python loop;
- ``compiled``: the same with the compiled stepping core (flexcosim.master.compiled_core);
- ``floor``: a bare loop doing only those 8 calls through the slaves' pre-bound ctypes
  functions and the 2 copies: the least any Python master on FMPy can spend;
- ``libcosim``: libcosim on the same system as an .ssp (set-up included).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

# pythonfmu's builder, imported before any FMU runs in this process. A pythonfmu FMU that ships
# pythonfmu under its own name (the unpatched null FMU, or FMUs of older builds), instantiated
# while the host has not imported pythonfmu yet, makes ``pythonfmu`` its extracted copy; the
# builder imported from there finds no binaries and writes a null FMU without them ("Cannot
# find shared library FlexcosimNullSlave.so" when run after bench_master).
import pythonfmu.builder  # noqa: F401

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_plant import build_null_fmu  # noqa: E402
from timing import interleaved  # noqa: E402

STEPS = 10_000
STEP = 1e-3


def _chain(tmp: Path):
    from flexcosim.system.model import System
    from flexcosim.system.ssp import write_ssp

    fmu = build_null_fmu(tmp)
    system = System("null-chain")
    for name in "abc":
        system.add_component(name, fmu)
    system.connect("a.y", "b.u")
    system.connect("b.y", "c.u")
    system.step_size, system.stop_time = STEP, STEPS * STEP
    archive = write_ssp(system, tmp / "null-chain.ssp")
    return system, archive


def _floor(system):
    from flexcosim.master.fmu_instance import FmuCache, FmuInstance

    cache = FmuCache()
    slaves = [FmuInstance(component, cache) for component in system.components.values()]
    for slave in slaves:
        slave.prepare(["u"], ["y"])
        slave.instantiate(0.0, STEPS * STEP)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
    steps = [(s.do_step_call, s.step_start, s.step_length) for s in slaves]
    gets = [s.get_outputs_call for s in slaves]
    sets = [slaves[1].set_inputs_call, slaves[2].set_inputs_call]
    a_out, b_out = slaves[0].output_values, slaves[1].output_values
    b_in, c_in = slaves[1].input_values, slaves[2].input_values

    def run() -> None:
        for k in range(STEPS):
            t = k * STEP
            for call, step_time, step_size in steps:
                step_time.value = t
                step_size.value = STEP
                if call():
                    raise RuntimeError("fmi2DoStep failed")
            for call in gets:
                if call():
                    raise RuntimeError("fmi2GetReal failed")
            b_in[0] = a_out[0]
            c_in[0] = b_out[0]
            for call in sets:
                if call():
                    raise RuntimeError("fmi2SetReal failed")

    return run


def run(build: Path, rounds: int = 5) -> dict:
    """Median microseconds per step of our master, the Python floor and libcosim."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from flexcosim.master import compiled_core as core
    from flexcosim.master.execution import Master

    log_output_level(CosimLogLevel.WARNING)
    with tempfile.TemporaryDirectory() as tmp:
        system, archive = _chain(Path(tmp))
        floor = _floor(system)

        def master() -> None:
            Master(system, algorithm="jacobi", record=["a.y"], core="python").run()

        def compiled() -> None:
            Master(system, algorithm="jacobi", record=["a.y"], core="compiled").run()

        def libcosim() -> None:
            execution = CosimExecution.from_ssp_file(str(archive))
            if not execution.simulate_until(round(STEPS * STEP * 1e9)):
                raise RuntimeError("libcosim failed")

        variants = {"master": master, "floor": floor, "libcosim": libcosim}
        if core.available():
            variants["compiled"] = compiled
        median, samples = interleaved(variants, rounds, STEPS)
    return {"us_per_step": median, "samples": samples,
            "floor_over_libcosim": median["floor"] / median["libcosim"]}


def report(result: dict) -> str:
    us = result["us_per_step"]
    return "\n".join([
        "| three no-op FMUs in a chain, Jacobi, 1 ms | us per macro step |",
        "|---|---|",
        f"| our master, Python loop (recording one output) | {us['master']:.1f} |",
        *([f"| our master, compiled stepping core | {us['compiled']:.1f} |"] if "compiled" in us else []),
        f"| floor: only the 8 FMI calls and 2 copies, pre-bound ctypes | {us['floor']:.1f} |",
        f"| libcosim on the same .ssp (set-up included) | {us['libcosim']:.1f} |",
        "",
        f"floor / libcosim = {result['floor_over_libcosim']:.2f}",
    ])
