"""Cost of one 1 ms step of the plant: through FMPy, in pure Python, and FMI overhead alone.

Three ways of advancing the plant by one 1 ms communication step, measured side by side in
the same process and interleaved round by round (the machines are shared and noisy: compare
ratios from one run, not seconds across runs):

- ``fmu``: FlexibleLinkPlant.fmu through FMPy's FMU2Slave: setReal(tau), doStep, getReal of
  theta, dtheta, tau_applied, Omega (what a master does each step);
- ``pure``: flexlink_dynamics.rk4_advance called directly (the same RK4, no FMI);
- ``overhead``: the same FMI calls on a pythonfmu slave whose doStep does nothing.
"""

from __future__ import annotations

import functools
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "fmus" / "plant"))
sys.path.insert(0, str(REPO / "fmus" / "common"))
sys.path.insert(0, str(REPO / "tests" / "helpers"))

STEP = 1e-3

from timing import interleaved  # noqa: E402


def fmu_loop(fmu_path: Path, inputs, outputs, sequence: list | None = None,
             start_values: dict | None = None):
    """(run(n), driven): n steps of setReal(inputs), doStep, getReal(outputs) at 1 ms.

    The inputs are ``sequence[i % len(sequence)]`` at step i (by default 0.1 for every input).
    FMPy's ctypes functions are called with arrays built once: what a lean master does.
    """
    import ctypes

    from fmu_driver import DrivenFmu

    driven = DrivenFmu(fmu_path, start_values=start_values)
    fmu = driven.fmu
    n_in, n_out = len(inputs), len(outputs)
    in_vr = (ctypes.c_uint * n_in)(*[driven.vr[n] for n in inputs])
    out_vr = (ctypes.c_uint * n_out)(*[driven.vr[n] for n in outputs])
    in_val = (ctypes.c_double * n_in)()
    out_val = (ctypes.c_double * n_out)()
    set_real, get_real, do_step = fmu.fmi2SetReal, fmu.fmi2GetReal, fmu.fmi2DoStep
    component = fmu.component
    sequence = sequence or [(0.1,) * n_in]
    period = len(sequence)
    state = {"k": 0}

    def run(n: int) -> None:
        k = state["k"]
        for i in range(k, k + n):
            in_val[:] = sequence[i % period][:n_in]
            set_real(component, in_vr, n_in, in_val)
            do_step(component, i * STEP, STEP, 1)
            get_real(component, out_vr, n_out, out_val)
        state["k"] = k + n

    return run, driven


def _pure_loop():
    import flexlink_dynamics as dyn

    model = dyn.FlexibleLinkModel()
    box = {"x": model.initial_state(), "k": 0}

    def run(n: int) -> None:
        x, k = box["x"], box["k"]
        for i in range(k, k + n):
            x = dyn.rk4_advance(model, i * STEP, x, STEP, 0.1, 0.0, 2e-3)
            model.outputs(i * STEP + STEP, x, 0.1, 0.0)
        box["x"], box["k"] = x, k + n

    return run


def build_null_fmu(out_dir: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(HERE / "null_slave_fmu.py", dest=out_dir))


def run(build: Path, rounds: int = 7, steps_per_round: int = 2000) -> dict:
    """Median microseconds per step of each variant, and their ratios."""
    with tempfile.TemporaryDirectory() as tmp:
        null_fmu = build_null_fmu(Path(tmp))
        fmu_run, plant = fmu_loop(build / "fmus" / "FlexibleLinkPlant.fmu", ["tau"],
                                   ["theta", "dtheta", "tau_applied", "Omega"])
        null_run, null = fmu_loop(null_fmu, ["u"], ["y", "y", "y", "y"])
        pure_run = _pure_loop()
        variants = {"fmu": fmu_run, "pure": pure_run, "overhead": null_run}
        for loop in variants.values():
            loop(200)  # warm-up
        median, _ = interleaved({name: functools.partial(loop, steps_per_round)
                                 for name, loop in variants.items()}, rounds, steps_per_round)
        plant.close()
        null.close()
    return {
        "us_per_step": median,
        "ratio_fmu_over_pure": median["fmu"] / median["pure"],
        "overhead_share_of_fmu": median["overhead"] / median["fmu"],
    }


def report(result: dict) -> str:
    us = result["us_per_step"]
    lines = [
        "| plant, one 1 ms step | us per step |",
        "|---|---|",
        f"| FMU through FMPy (setReal, doStep, getReal x4) | {us['fmu']:.1f} |",
        f"| pure module (rk4_advance + outputs) | {us['pure']:.1f} |",
        f"| FMI overhead alone (no-op pythonfmu slave, same calls) | {us['overhead']:.1f} |",
        "",
        f"FMU / pure = {result['ratio_fmu_over_pure']:.2f}; "
        f"overhead share of the FMU step = {100 * result['overhead_share_of_fmu']:.0f} %",
    ]
    return "\n".join(lines)
