"""Cost of one 1 ms step of the controller, per law: through FMPy against the pure module.

For each law (1..5) two ways of taking one communication step, measured side by side in the
same process and interleaved round by round (the machines are shared and noisy: compare
ratios from one run, not seconds across runs):

- ``fmu``: NesoAtsmcController.fmu through FMPy's FMU2Slave: setReal of the five inputs
  (y, r, dr, ddr, tau_applied), doStep, getReal of the seven outputs (u, e, s, x1_hat,
  x2_hat, Omega_hat, theta_hat): what a master does each step;
- ``pure``: neso_atsmc_laws.NesoAtsmcModel called directly, ``output`` then ``advance``
  (the same work the FMU does per step: one output evaluation at the point, one advance);

and, once, ``overhead``: the same FMI calls (five values set, seven read) on a pythonfmu
slave whose doStep does nothing (benchmarks/null_slave_fmu.py).

The inputs are one precomputed tracking-like sequence (y lags r = sin t by 2 mrad and
carries a small ripple), the same for every variant, so that every law works on non-zero
errors and its branches are those of a real run.
"""

from __future__ import annotations

import functools
import math
import sys
import tempfile
from pathlib import Path

from bench_plant import build_null_fmu, fmu_loop
from timing import interleaved

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "fmus" / "controller"))
sys.path.insert(0, str(REPO / "fmus" / "common"))
sys.path.insert(0, str(REPO / "tests" / "helpers"))

STEP = 1e-3
LAWS = (1, 2, 3, 4, 5)
LAW_NAMES = {1: "ATSMC (eq. 17)", 2: "chattering-free ATSMC (eq. 28)",
             3: "adaptive super-twisting TSMC", 4: "linear ADRC", 5: "PID"}
INPUTS = ("y", "r", "dr", "ddr", "tau_applied")
OUTPUTS = ("u", "e", "s", "x1_hat", "x2_hat", "Omega_hat", "theta_hat")
PERIOD = 20_000  # length of the input sequence, cycled (20 s at 1 ms)


def _input_sequence() -> list[tuple[float, float, float, float, float]]:
    rows = []
    for k in range(PERIOD):
        t = k * STEP
        y = math.sin(t - 0.002) + 1e-4 * math.sin(50.0 * t)
        rows.append((y, math.sin(t), math.cos(t), -math.sin(t), 0.3 * math.cos(t)))
    return rows


def _pure_loop(law: int, sequence: list):
    import neso_atsmc_laws as laws

    model = laws.NesoAtsmcModel({"law": law})
    model.initialize(0.0, sequence[0][0])
    output, advance = model.output, model.advance
    state = {"k": 0}

    def run(n: int) -> None:
        k = state["k"]
        for i in range(k, k + n):
            t = i * STEP
            y, r, dr, ddr, tau = sequence[i % PERIOD]
            output(t, y, r, dr, ddr, tau)
            advance(t, STEP, y, r, dr, ddr, tau)
        state["k"] = k + n

    return run


def run(build: Path, rounds: int = 7, steps_per_round: int = 2000) -> dict:
    """Median microseconds per step of each variant and law, and the FMU / pure ratios."""
    sequence = _input_sequence()
    controller_fmu = build / "fmus" / "NesoAtsmcController.fmu"
    with tempfile.TemporaryDirectory() as tmp:
        null_fmu = build_null_fmu(Path(tmp))
        variants: dict[str, object] = {}
        instances = []
        for law in LAWS:
            first = dict(zip(INPUTS, sequence[0]))
            fmu_run, driven = fmu_loop(controller_fmu, INPUTS, OUTPUTS, sequence,
                                        {"law": law, **first})
            instances.append(driven)
            variants[f"fmu{law}"] = fmu_run
            variants[f"pure{law}"] = _pure_loop(law, sequence)
        null_run, null = fmu_loop(null_fmu, ("u",) * len(INPUTS), ("y",) * len(OUTPUTS), sequence)
        instances.append(null)
        variants["overhead"] = null_run
        for loop in variants.values():
            loop(200)  # warm-up
        median, _ = interleaved({name: functools.partial(loop, steps_per_round)
                                 for name, loop in variants.items()}, rounds, steps_per_round)
        for driven in instances:
            driven.close()
    per_law = {
        str(law): {
            "fmu": median[f"fmu{law}"],
            "pure": median[f"pure{law}"],
            "ratio_fmu_over_pure": median[f"fmu{law}"] / median[f"pure{law}"],
            "fmu_minus_pure": median[f"fmu{law}"] - median[f"pure{law}"],
        }
        for law in LAWS
    }
    return {
        "us_per_step": per_law,
        "overhead_us_per_step": median["overhead"],
        "rounds": rounds,
        "steps_per_round": steps_per_round,
    }


def report(result: dict) -> str:
    overhead = result["overhead_us_per_step"]
    lines = [
        "| controller law, one 1 ms step | FMU through FMPy, us | pure module, us "
        "| FMU / pure | FMU - pure, us |",
        "|---|---|---|---|---|",
    ]
    for law, row in result["us_per_step"].items():
        lines.append(
            f"| {law}: {LAW_NAMES[int(law)]} | {row['fmu']:.1f} | {row['pure']:.1f} "
            f"| {row['ratio_fmu_over_pure']:.2f} | {row['fmu_minus_pure']:.1f} |")
    lines += [
        "",
        "FMU: setReal of 5 inputs, doStep, getReal of 7 outputs; pure: NesoAtsmcModel.output + "
        f"advance. FMI overhead alone (no-op pythonfmu slave, same calls): {overhead:.1f} us "
        f"per step. Medians of {result['rounds']} interleaved rounds of "
        f"{result['steps_per_round']} steps.",
    ]
    return "\n".join(lines)
