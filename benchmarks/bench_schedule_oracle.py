"""The best step schedule there is: a bound for every adaptive master on the work-precision cases.

For one case of ``bench_work_precision`` (5 s, native archive, RMS theta error on the 10 ms grid
against Gauss-Seidel at 1e-5 s), the macro step is made piecewise constant over windows of
``--window`` s, and the schedule with the fewest doSteps at a given error is found:

1. the error signal of a run of the current schedule (at first uniform at ``--base``), e*(t),
   and for each window w that of the run whose step there alone is doubled, give the error's
   derivative G_w(t) with respect to the window's step (the hold is first order, so near the
   schedule e(t) is linear in the steps: e(t) = e*(t) + sum_w (h_w - h*_w) G_w(t));
2. SLSQP (scipy) minimises the doSteps sum_w 3 W / h_w under RMS(e) <= target in that model,
   each step within a factor TRUST of the current one (where the model holds);
3. the schedule found is run for real and becomes the current one; after ``--rounds`` rounds
   its doSteps are divided by those fixed Gauss-Seidel needs for the error it really reaches
   (log-log interpolation, as in bench_work_precision); the best real round is kept.

No step-size rule that keeps a step over each window can take fewer doSteps at that error
than this schedule (up to the linear model, which the real run checks), whatever its error
estimate: docs/cosimulation.md#what-keeps-the-bars-out-of-reach-measured.

Usage: python benchmarks/bench_schedule_oracle.py [--build build] [--cases e1-law2-pp ...]
[--window 0.2] [--base 5e-4] [--rounds 2] (writes benchmarks/results/schedule_oracle.json)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

import bench_work_precision as wp  # noqa: E402  (the cases, runs and error of the work-precision bench)

#: the errors the schedule is asked for: those of fixed Gauss-Seidel at these steps
TARGET_STEPS = [5e-4, 1e-3]
MIN_STEP, MAX_STEP = 5e-5, 1e-2
#: how far a round may move each window's step from the current schedule's (a factor)
TRUST = 4.0


def _errors(archive: Path, reference, replay: tuple[float, ...] | None = None,
            step: float = 1e-3) -> tuple[np.ndarray, int]:
    """The error of theta on the grid and the doSteps of a run: fixed ``step`` or ``replay``."""
    from flexcosim.master.adaptive import AdaptiveSettings

    adaptive = AdaptiveSettings(replay=replay) if replay is not None else None
    time_, theta, point = wp._ours(archive, "gauss-seidel", step, adaptive)
    grid = np.arange(0.0, wp.STOP + wp.GRID / 2, wp.GRID)
    return np.interp(grid, time_, theta) - np.interp(grid, *reference), point["do_steps"]


def schedule_points(steps: list[float], window: float) -> tuple[float, ...]:
    """Communication points: window w split into equal steps of about steps[w]."""
    points = []
    for w, step in enumerate(steps):
        start, end = w * window, min((w + 1) * window, wp.STOP)
        n = max(1, round((end - start) / step))
        points += [start + (end - start) * k / n for k in range(1, n + 1)]
    points[-1] = wp.STOP
    return tuple(points)


def _model(archive: Path, reference, window: float, steps: list[float]):
    """e* and the G_w of the linear model at the schedule ``steps`` (step 1 above)."""
    e_now, _ = _errors(archive, reference, schedule_points(steps, window))
    gradients = []
    for w in range(len(steps)):
        doubled = list(steps)
        doubled[w] = 2 * steps[w]
        e, _ = _errors(archive, reference, schedule_points(doubled, window))
        gradients.append((e - e_now) / steps[w])
    return e_now, np.array(gradients)


def best_schedule(e_now: np.ndarray, gradients: np.ndarray, steps: list[float], window: float,
                  target: float) -> list[float]:
    """The steps per window with the fewest doSteps and a modelled RMS error <= target, each
    within TRUST of ``steps`` (step 2 above)."""
    from scipy.optimize import minimize

    current = np.asarray(steps)

    def rms(log_steps):
        return float(np.sqrt(np.mean((e_now + (np.exp(log_steps) - current) @ gradients) ** 2)))

    bounds = [(math.log(max(MIN_STEP, h / TRUST)), math.log(min(MAX_STEP, h * TRUST)))
              for h in current]
    found = minimize(lambda x: float(np.sum(3 * window / np.exp(x))), np.log(current),
                     method="SLSQP", bounds=bounds,
                     constraints=[{"type": "ineq", "fun": lambda x: 1.0 - rms(x) / target}],
                     options={"maxiter": 300})
    return np.exp(found.x).tolist()


def _round_row(archive: Path, reference, fixed: list[dict], steps: list[float], window: float,
               target: float) -> dict:
    error, do_steps = _errors(archive, reference, schedule_points(steps, window))
    reached = float(np.sqrt(np.mean(error ** 2)))
    fixed_work = wp.fixed_work_at(fixed, reached)
    return {"target": target, "rms_theta": reached, "do_steps": do_steps,
            "fixed_do_steps": fixed_work, "ratio": do_steps / fixed_work if fixed_work else None,
            "steps": steps}


def run_case(case: str, build: Path, window: float, base: float, rounds: int,
             progress=print) -> dict:
    archive = build / "ssp" / "native" / f"{wp.CASES[case]}.ssp"
    ref = wp._ours(archive, "gauss-seidel", wp.REFERENCE_STEP)
    reference = (ref[0], ref[1])
    fixed = [wp._point("fixed gauss-seidel", step, wp._ours(archive, "gauss-seidel", step), reference)
             for step in wp.FIXED_STEPS]
    rows = []
    for target_step in TARGET_STEPS:
        target = next(p["rms_theta"] for p in fixed if p["setting"] == target_step)
        steps, best = [base] * round(wp.STOP / window), None
        for round_ in range(rounds):
            e_now, gradients = _model(archive, reference, window, steps)
            steps = best_schedule(e_now, gradients, steps, window, target)
            row = _round_row(archive, reference, fixed, steps, window, target)
            progress(f"{case}: target {target:.3g} rad, round {round_ + 1}: {row['rms_theta']:.3g} "
                     f"rad at {row['do_steps']:,} doSteps, {row['ratio'] or math.nan:.2f} times "
                     "the fixed step's")
            if row["ratio"] and (best is None or row["ratio"] < best["ratio"]):
                best = row
        rows.append(best or row)
    return {"window": window, "base": base, "rounds": rounds, "schedules": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--cases", nargs="*", choices=sorted(wp.CASES),
                        default=["e1-law2", "e1-law2-pp", "e1-law4-pp"])
    parser.add_argument("--window", type=float, default=0.2, help="seconds (default 0.2)")
    parser.add_argument("--base", type=float, default=5e-4,
                        help="the uniform step the model is linearised at (default 5e-4 s)")
    parser.add_argument("--rounds", type=int, default=2,
                        help="linearise, optimise, run: this many times (default 2)")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: must be at least 1")
    if not 0.0 < args.window <= wp.STOP:
        parser.error(f"--window {args.window}: must lie in (0, {wp.STOP:g}] s")
    results = {case: run_case(case, Path(args.build), args.window, args.base, args.rounds)
               for case in args.cases}
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "schedule_oracle.json").write_text(json.dumps(results, indent=2))
    print("| case | target [rad] | reached [rad] | doSteps | fixed GS at that error | ratio |")
    print("|---|---|---|---|---|---|")
    for case, result in results.items():
        for row in result["schedules"]:
            fixed = f"{row['fixed_do_steps']:,.0f}" if row["fixed_do_steps"] else "out of range"
            ratio = f"{row['ratio']:.2f}" if row["ratio"] else ""
            print(f"| {case} | {row['target']:.3g} | {row['rms_theta']:.3g} | {row['do_steps']:,} | "
                  f"{fixed} | {ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
