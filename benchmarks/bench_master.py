"""Wall time per macro step of the closed loop: our master against libcosim and bare loops.

The plant-controller-reference system of Example 1 with the chattering-free law (the
``example1-cf-atsmc.ssp`` archive: law 1 diverges under libcosim's Jacobi scheme at 1 ms, see
flexcosim/master/execution.py), 1 ms over 20 s, measured side by side in one process, interleaved
round by round, medians:

- ``master_jacobi`` / ``master_gs``: flexcosim.master.execution.Master on the .ssp (recording every
  step, all outputs), Jacobi and Gauss-Seidel, with the Python stepping loop;
- ``core_jacobi`` / ``core_gs``: the same with the compiled stepping core (flexcosim.master.compiled_core),
  when a C compiler is present;
- ``fmpy_loop``: a bare FMPy loop doing the Jacobi calls through FMU2Slave's Python methods
  (setReal/getReal/doStep by value-reference lists), what a user would write by hand;
- ``libcosim``: libcosim's fixed-step algorithm on the same .ssp (numWorkerThreads="0" from the
  archive's OSP annotation), recording the same variables with a time-series observer;
- ``pure``: the pure modules coupled in a plain Python loop (no FMI at all): the floor.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
for folder in ("common", "plant", "controller", "reference"):
    sys.path.insert(0, str(REPO / "fmus" / folder))
sys.path.insert(0, str(REPO / "tests" / "helpers"))
sys.path.insert(0, str(HERE))

from timing import interleaved  # noqa: E402

STOP = 20.0
STEP = 1e-3
ARCHIVE = "example1-cf-atsmc.ssp"


def _master(archive: Path, algorithm: str, core: str = "python"):
    from flexcosim.master.execution import Master
    from flexcosim.system.ssp import read_system

    system = read_system(archive)

    def run() -> float:
        result = Master(system, algorithm=algorithm, core=core).run(stop_time=STOP)
        if result.error:
            raise RuntimeError(str(result.error))
        return float(result.data["plant.theta"][-1])

    return run


def _fmpy_loop(archive: Path):
    from fmu_driver import DrivenFmu

    from flexcosim.system.ssp import read_system

    system = read_system(archive)
    parameters = {name: c.parameters for name, c in system.components.items()}
    fmus = {name: c.fmu for name, c in system.components.items()}

    def run() -> float:
        ref = DrivenFmu(fmus["reference"], "reference", parameters["reference"])
        ctl = DrivenFmu(fmus["controller"], "controller", parameters["controller"])
        plant = DrivenFmu(fmus["plant"], "plant", parameters["plant"])
        vr_r = [ref.vr[n] for n in ("r", "dr", "ddr")]
        vr_ci = [ctl.vr[n] for n in ("r", "dr", "ddr", "y", "tau_applied")]
        vr_u = [ctl.vr["u"]]
        vr_p = [plant.vr[n] for n in ("theta", "tau_applied")]
        vr_tau = [plant.vr["tau"]]
        theta = 0.0
        n = round(STOP / STEP)
        for k in range(n + 1):
            r = ref.fmu.getReal(vr_r)
            u = ctl.fmu.getReal(vr_u)
            theta, tau_applied = plant.fmu.getReal(vr_p)
            ctl.fmu.setReal(vr_ci, [*r, theta, tau_applied])
            plant.fmu.setReal(vr_tau, u)
            if k == n:
                break
            t = k * STEP
            for driven in (ref, ctl, plant):
                driven.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
        for driven in (ref, ctl, plant):
            driven.close()
        return theta

    return run


def _libcosim(archive: Path):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    def run() -> float:
        execution = CosimExecution.from_ssp_file(str(archive))
        observer = CosimObserver.create_time_series()
        execution.add_observer(observer)
        slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
        plant = slaves["plant"]
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
        observer.start_time_series(plant, refs["theta"], CosimVariableType.REAL)
        for name in ("controller", "reference"):
            index = slaves[name]
            for v in execution.slave_variables(index):
                if v.causality == 2:  # outputs
                    observer.start_time_series(index, v.reference, CosimVariableType.REAL)
        for name, index in slaves.items():
            if name != "plant":
                continue
            for v in execution.slave_variables(index):
                if v.causality == 2 and v.reference != refs["theta"]:
                    observer.start_time_series(index, v.reference, CosimVariableType.REAL)
        if not execution.simulate_until(round(STOP * 1e9)):
            raise RuntimeError("libcosim simulation failed")
        return float("nan")

    return run


def _pure():
    import flexlink_dynamics as dyn
    import neso_atsmc_laws as laws
    import reference_trajectories as traj

    def run() -> float:
        plant = dyn.FlexibleLinkModel()
        controller = laws.NesoAtsmcModel({"law": 2})
        reference_parameters = dict(traj.DEFAULT_PARAMETERS)
        x = plant.initial_state()
        controller.initialize(0.0, x[0])
        n = round(STOP / STEP)
        for k in range(n):
            t = k * STEP
            r, dr, ddr = traj.reference(t, reference_parameters)
            u = controller.output(t, x[0], r, dr, ddr, 0.0)[0]
            tau_applied = plant.saturate(u)
            plant.outputs(t, x, u, 0.0)
            controller.advance(t, STEP, x[0], r, dr, ddr, tau_applied)
            x = dyn.rk4_advance(plant, t, x, STEP, u, 0.0, 2e-3)
        return x[0]

    return run


def run(build: Path, rounds: int = 7) -> dict:
    """Median wall time per macro step [us] of each variant, and ratios to our master."""
    archive = build / "ssp" / ARCHIVE
    from flexcosim.master import compiled_core as core

    variants = {
        "master_jacobi": _master(archive, "jacobi"),
        "master_gs": _master(archive, "gauss-seidel"),
        "fmpy_loop": _fmpy_loop(archive),
        "libcosim": _libcosim(archive),
        "pure": _pure(),
    }
    if core.available():
        variants["core_jacobi"] = _master(archive, "jacobi", "compiled")
        variants["core_gs"] = _master(archive, "gauss-seidel", "compiled")
    n_steps = round(STOP / STEP)
    median, samples = interleaved(variants, rounds, n_steps)
    return {
        "system": ARCHIVE,
        "stop_time": STOP,
        "step": STEP,
        "rounds": rounds,
        "us_per_step": median,
        "libcosim_over_master_jacobi": median["libcosim"] / median["master_jacobi"],
        "fmpy_loop_over_master_jacobi": median["fmpy_loop"] / median["master_jacobi"],
        "master_jacobi_over_pure": median["master_jacobi"] / median["pure"],
        "samples": samples,
    }


def report(result: dict) -> str:
    us = result["us_per_step"]
    base = us["master_jacobi"]
    rows = [
        ("our master, Jacobi (records all outputs every step)", "master_jacobi"),
        ("our master, Gauss-Seidel (records all outputs every step)", "master_gs"),
        ("our master, Jacobi, compiled stepping core", "core_jacobi"),
        ("our master, Gauss-Seidel, compiled stepping core", "core_gs"),
        ("bare FMPy loop (FMU2Slave methods, no recording)", "fmpy_loop"),
        ("libcosim fixed-step, numWorkerThreads=0 (time series of all outputs)", "libcosim"),
        ("pure modules in a plain Python loop (no FMI)", "pure"),
    ]
    lines = [f"| {result['system']}, 1 ms, {result['stop_time']:g} s | us per macro step | "
             "relative to our Jacobi |", "|---|---|---|"]
    for label, key in rows:
        if key not in us:
            continue
        lines.append(f"| {label} | {us[key]:.1f} | {us[key] / base:.2f} |")
    lines.append("")
    lines.append(f"libcosim / our master (Jacobi) = {result['libcosim_over_master_jacobi']:.2f}; "
                 f"our master / pure modules = {result['master_jacobi_over_pure']:.2f}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run(REPO / "build")))
