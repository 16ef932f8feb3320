"""Work-precision: RMS error of theta against FMU doSteps and wall time, fixed against adaptive.

Cases: Example 1 with law 2 (``example1-cf-atsmc``) and law 4 (``example1-ladrc``), on the
paper's sinusoid and on the pick-and-place reference (``-pick-and-place`` archives, the
default cases), and law 1 (``example1-atsmc``, the switching law) and Example 2 with law 2
(``example2-cf-atsmc``), the native archives (the same results as the pythonfmu ones,
faster), ``STOP`` seconds.
Methods (default): our master at fixed Gauss-Seidel steps (compiled core), adaptive with the
prediction estimate (Gauss-Seidel, rtol = atol over ``TOLERANCES``; the compiled core, or
``--core python``) and
libcosim's ecco on the archive's power bond (tests/helpers/libcosim_runs.py); with
``--all-methods`` also fixed Jacobi, fixed Gauss-Seidel with input extrapolation K = 1, the
other error estimates, doubling with K = 1, a hand-made schedule and libcosim's fixed step.
The error of each run is the RMS of theta - theta_ref over the grid t = k * 10 ms (every
fixed step here lands on it; adaptive and ecco rows are linearly interpolated onto it),
against one Gauss-Seidel reference at ``REFERENCE_STEP``.
doSteps: fmi2DoStep calls over all FMUs, rejected attempts included (fixed: 3 per step).

At equal error (``equal_error_ratios``): each adaptive and ecco point's doSteps over those
fixed Gauss-Seidel needs for the same RMS error (log-log interpolation along the fixed steps).

Usage: python benchmarks/bench_work_precision.py [--build build] [--cases e1-law2 ...]
[--all-methods] [--stop 5] [--integrations 2] [--set NAME=VALUE] (writes
benchmarks/results/work_precision.json and work_precision-<case>.png)
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE.parent / "tests" / "helpers")]

CASES = {"e1-law2": "example1-cf-atsmc", "e1-law4": "example1-ladrc",
         "e1-law2-pp": "example1-cf-atsmc-pick-and-place",
         "e1-law4-pp": "example1-ladrc-pick-and-place",
         "e2-law2": "example2-cf-atsmc", "e1-law1": "example1-atsmc"}
DEFAULT_CASES = ["e1-law2", "e1-law4", "e1-law2-pp", "e1-law4-pp"]
#: the stepping core of the adaptive runs: "auto" steps the prediction estimate in C (the
#: others on the Python loop), "python" all on the Python loop (the same doSteps and errors)
CORE = "auto"
STOP = 5.0
REFERENCE_STEP = 1e-5
GRID = 1e-2
FIXED_STEPS = [1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3]
LIBCOSIM_STEPS = [5e-4, 1e-3, 2e-3]
TOLERANCES = {"prediction": [3e-2, 1e-2, 3e-3, 1e-3], "doubling": [1e-2, 1e-3, 1e-4],
              "extrapolation": [1e-1, 1e-2, 1e-3]}
#: adaptive doubling with K = 1: its estimate assumes the hold's first order, so the steps are
#: cautious and small tolerances cost minutes (1e-2 took 381,303 doSteps on e1-law2)
TOLERANCES_K1 = [1e-1, 1e-2]
ECCO_TOLERANCES = [1e-3, 1e-4, 1e-5]
#: a hand-made two-phase schedule: (step until T, T, step after): where the error arises
SCHEDULES = [(1e-4, 1.0, 2e-3), (2e-4, 1.0, 5e-3), (5e-4, 1.0, 5e-3)]
#: parameter values set on every run of ours (``--set``, e.g. controller.reading=2, the
#: controller's continuous reading); libcosim's runs take the archive as it is, so with any
#: set they are left out
PARAMETERS: dict[str, int | float] = {}


def _system(archive: Path):
    from flexcosim.system.ssp import read_system

    system = read_system(archive)
    for reference, value in PARAMETERS.items():
        system.set_parameter(reference, value)
    return system


def _ours(archive: Path, algorithm: str, step: float, adaptive=None, extrapolation: int = 0):
    from flexcosim.master.execution import Master

    master = Master(_system(archive), step_size=step, algorithm=algorithm,
                    record=["plant.theta"], core=CORE if adaptive else "auto", adaptive=adaptive,
                    extrapolation=extrapolation)
    start = time.perf_counter()
    result = master.run(stop_time=STOP)  # the module's STOP (main's --stop sets it)
    wall = time.perf_counter() - start
    if not result.ok:
        return None
    do_steps = result.steps.do_steps if result.steps else 3 * result.steps_done
    point = {"wall": wall, "do_steps": do_steps}
    if result.steps:
        point.update(accepted=result.steps.n_accepted, rejected=result.steps.n_rejected)
    return result.data["time"], result.data["plant.theta"], point


def _rms(time_, theta, reference) -> float:
    grid = np.arange(0.0, STOP + GRID / 2, GRID)
    t_ref, th_ref = reference
    ref = np.interp(grid, t_ref, th_ref)
    run = np.interp(grid, time_, theta)
    return float(np.sqrt(np.mean((run - ref) ** 2)))


def _point(label: str, value, outcome, reference) -> dict:
    if outcome is None:
        return {"method": label, "setting": value, "bounded": False}
    time_, theta, point = outcome
    if not np.all(np.isfinite(theta)) or np.max(np.abs(theta)) > 100:
        return {"method": label, "setting": value, "bounded": False, **point}
    return {"method": label, "setting": value, "bounded": True,
            "rms_theta": _rms(time_, theta, reference), **point}


def run_case(archive: Path, progress=print, all_methods: bool = False) -> list[dict]:
    """Every method on one archive: a list of points (method, setting, rms, doSteps, wall);
    the default methods, or with ``all_methods`` every one (the module's docstring)."""
    import libcosim_runs

    from flexcosim.master.adaptive import AdaptiveSettings

    ref = _ours(archive, "gauss-seidel", REFERENCE_STEP)
    reference = (ref[0], ref[1])
    points = []
    for algorithm in ("gauss-seidel", "jacobi") if all_methods else ("gauss-seidel",):
        for step in FIXED_STEPS:
            points.append(_point(f"fixed {algorithm}", step, _ours(archive, algorithm, step), reference))
    for tol in TOLERANCES["prediction"]:
        settings = AdaptiveSettings(rtol=tol, atol=tol, estimate="prediction")
        points.append(_point("adaptive prediction", tol,
                             _ours(archive, "gauss-seidel", 1e-3, settings), reference))
        progress(f"  {archive.stem}: adaptive prediction {tol:g}: {points[-1]}")
    for tol in ECCO_TOLERANCES if not PARAMETERS else ():
        points.append(_point("libcosim ecco", tol, _libcosim(
            lambda tol=tol: libcosim_runs.run_ecco(archive, STOP, ["plant.theta"], rtol=tol, atol=tol)),
            reference))
        progress(f"  {archive.stem}: ecco {tol:g}: {points[-1]}")
    if all_methods:
        points += _other_methods(archive, reference, progress)
    return points


def _other_methods(archive: Path, reference, progress) -> list[dict]:
    """The methods of ``--all-methods`` beyond the default ones."""
    import libcosim_runs

    from flexcosim.master.adaptive import AdaptiveSettings

    points = []
    for step in FIXED_STEPS:
        points.append(_point("fixed gauss-seidel K=1", step,
                             _ours(archive, "gauss-seidel", step, extrapolation=1), reference))
    for estimate in ("doubling", "extrapolation"):
        for tol in TOLERANCES[estimate]:
            settings = AdaptiveSettings(rtol=tol, atol=tol, estimate=estimate)
            points.append(_point(f"adaptive {estimate}", tol,
                                 _ours(archive, "gauss-seidel", 1e-3, settings), reference))
            progress(f"  {archive.stem}: adaptive {estimate} {tol:g}: {points[-1]}")
    for tol in TOLERANCES_K1:
        settings = AdaptiveSettings(rtol=tol, atol=tol, estimate="doubling")
        points.append(_point("adaptive doubling K=1", tol,
                             _ours(archive, "gauss-seidel", 1e-3, settings, extrapolation=1), reference))
        progress(f"  {archive.stem}: adaptive doubling K=1 {tol:g}: {points[-1]}")
    for fine, switch, coarse in SCHEDULES:
        points.append(_point("schedule gauss-seidel", fine, _ours(
            archive, "gauss-seidel", 1e-3, AdaptiveSettings(replay=_schedule(fine, switch, coarse))),
            reference))
    if _moves(archive):
        points += _move_schedules(archive, reference, progress)
    for step in LIBCOSIM_STEPS if not PARAMETERS else ():
        points.append(_point("libcosim fixed", step, _libcosim(
            lambda step=step: libcosim_runs.run_fixed(archive, step, STOP, ["plant.theta"])),
            reference))
    return points


def _schedule(fine: float, switch: float, coarse: float) -> tuple[float, ...]:
    """Communication points: every ``fine`` up to ``switch``, then every ``coarse``."""
    n_fine, n_coarse = round(switch / fine), round((STOP - switch) / coarse)
    return tuple([k * fine for k in range(1, n_fine + 1)]
                 + [switch + k * coarse for k in range(1, n_coarse + 1)])


#: pick-and-place schedules that know the moves: (step in the moves and AFTER_MOVE s after
#: each, step in the rests)
MOVE_SCHEDULES = [(1e-4, 2e-3), (2e-4, 1e-3), (2e-4, 2e-3), (2e-4, 5e-3), (5e-4, 2e-3),
                  (5e-4, 5e-3)]
AFTER_MOVE = 0.2


def _moves(archive: Path) -> list[tuple[float, float]]:
    """The reference's moves, (start, end) where r' is not 0 at 1 ms, the first AFTER_MOVE s
    counted as one (the start-up); none for a reference that always moves (the sinusoid)."""
    rows = _signals(archive, 1e-3, ["reference.dr"])
    moving = np.abs(rows["reference.dr"]) > 0.0
    if moving.all() or not moving.any():
        return []
    edges = np.flatnonzero(np.diff(moving.astype(int))) + 1
    bounds = [0, *edges.tolist(), len(moving)]
    times = rows["time"]
    return [(0.0, 0.0)] + [(float(times[a]), float(times[min(b, len(times) - 1)]))
                           for a, b in itertools.pairwise(bounds) if moving[a]]


def _move_points(moves: list[tuple[float, float]], fine: float, coarse: float) -> tuple[float, ...]:
    """Communication points: every ``fine`` within each move and AFTER_MOVE s after it,
    every ``coarse`` elsewhere, landing on every window's ends."""
    windows = [(a, b + AFTER_MOVE) for a, b in moves]
    edges = sorted({min(x, STOP) for w in windows for x in w} | {STOP})
    points, t = [], 0.0
    while t < STOP - 1e-12:
        step = fine if any(a - 1e-12 <= t < b - 1e-12 for a, b in windows) else coarse
        t = min([t + step] + [e for e in edges if e > t + 1e-12])
        points.append(t)
    return tuple(points)


def _move_schedules(archive: Path, reference, progress) -> list[dict]:
    from flexcosim.master.adaptive import AdaptiveSettings

    moves, points = _moves(archive), []
    for fine, coarse in MOVE_SCHEDULES:
        replay = AdaptiveSettings(replay=_move_points(moves, fine, coarse))
        points.append(_point("schedule moves", fine, _ours(archive, "gauss-seidel", 1e-3, replay),
                             reference))
        points[-1]["rest_step"] = coarse
        progress(f"  {archive.stem}: moves at {fine:g}, rests at {coarse:g}: {points[-1]}")
    return points


def _libcosim(call):
    start = time.perf_counter()
    try:
        run = call()
    except (AssertionError, RuntimeError):
        return None
    wall = time.perf_counter() - start
    # libcosim reports nothing at t = 0: its rows start after the first step
    return run.time, run.values["plant.theta"], {"wall": wall, "do_steps": run.do_steps}


def where_error_arises(archive: Path, window: float = 0.5) -> dict:
    """Per window of ``window`` s: the RMS error of theta of fixed Gauss-Seidel at 1 ms and
    5 ms, that of dtheta and the error of the law's adaptive gain theta_hat at the window's
    end at 1 ms (what carries the reaching transient's error: docs/cosimulation.md#work-precision),
    the largest rate of change of the torque u at 0.5 ms, and the accepted steps adaptive
    prediction (1e-2), doubling (1e-3) and extrapolation (1e-2) take there."""
    from flexcosim.master.adaptive import AdaptiveSettings
    from flexcosim.master.execution import Master

    signals = ["plant.theta", "plant.dtheta", "controller.theta_hat", "controller.u"]
    ref = _signals(archive, REFERENCE_STEP, signals)
    grid = np.arange(0.0, STOP + GRID / 2, GRID)
    starts = np.arange(0.0, STOP - 1e-12, window)
    in_window = [(grid >= a) & (grid < a + window) for a in starts]
    rows = {"window_start": starts.tolist()}
    for step, label in ((1e-3, "1ms"), (5e-3, "5ms")):
        run = _signals(archive, step, signals)
        errors = {name: np.interp(grid, run["time"], run[name])
                  - np.interp(grid, ref["time"], ref[name]) for name in signals}
        rows[f"fixed_{label}_rms"] = [float(np.sqrt(np.mean(errors["plant.theta"][w] ** 2)))
                                      for w in in_window]
        if label == "1ms":
            rows["dtheta_1ms_rms"] = [float(np.sqrt(np.mean(errors["plant.dtheta"][w] ** 2)))
                                      for w in in_window]
            rows["theta_hat_1ms_end"] = [float(errors["controller.theta_hat"][w][-1])
                                         for w in in_window]
    torque = _signals(archive, 5e-4, ["controller.u"])
    rate = np.abs(np.diff(torque["controller.u"])) / 5e-4
    rows["max_du_dt_0.5ms"] = [float(rate[(torque["time"][1:] > a)
                                          & (torque["time"][1:] <= a + window)].max())
                               for a in starts]
    for estimate, tol in (("prediction", 1e-2), ("doubling", 1e-3), ("extrapolation", 1e-2)):
        result = Master(_system(archive), algorithm="gauss-seidel", record=["plant.theta"],
                        adaptive=AdaptiveSettings(rtol=tol, atol=tol, estimate=estimate)).run(STOP)
        start, ok = np.asarray(result.steps.start), np.asarray(result.steps.accepted)
        rows[f"{estimate}_steps"] = [int(np.sum(ok & (start >= a) & (start < a + window)))
                                     for a in starts]
    return rows


def _signals(archive: Path, step: float, names: list[str]):
    """A fixed Gauss-Seidel run of ``STOP`` s recording ``names`` (its structured rows)."""
    from flexcosim.master.execution import Master

    return Master(_system(archive), step_size=step, algorithm="gauss-seidel",
                  record=names).run(STOP).data


def best_fixed_at(points: list[dict], target: float) -> dict | None:
    """The cheapest fixed Gauss-Seidel or Jacobi run whose error is at most ``target``."""
    fitting = [p for p in points if p["method"].startswith("fixed") and p.get("bounded")
               and p["rms_theta"] <= target]
    return min(fitting, key=lambda p: p["do_steps"]) if fitting else None


def plot(case: str, points: list[dict], path: Path) -> Path:
    from flexcosim.figures.plots import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    methods = sorted({p["method"] for p in points})
    for method in methods:
        mine = [p for p in points if p["method"] == method and p.get("bounded")]
        if not mine:
            continue
        err = [p["rms_theta"] for p in mine]
        for axis, key in zip(axes, ("do_steps", "wall")):
            axis.loglog([p[key] for p in mine], err, "o-", markersize=3, label=method)
    for axis, label in zip(axes, ("FMU doSteps", "wall time [s]")):
        axis.set_xlabel(label)
        axis.set_ylabel("RMS error of theta [rad]")
        axis.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"work-precision, {case}, {STOP:g} s, against Gauss-Seidel at {REFERENCE_STEP:g} s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(build: Path, cases: list[str] | None = None, all_methods: bool = False) -> dict:
    results = {}
    for case in cases or DEFAULT_CASES:
        archive = build / "ssp" / "native" / f"{CASES[case]}.ssp"
        results[case] = run_case(archive, all_methods=all_methods)
        plot(case, results[case], HERE / "results" / f"work_precision-{case}.png")
    return {"stop_time": STOP, "reference_step": REFERENCE_STEP, "cases": results}


def work_at(points: list[dict], method: str, target: float) -> float | None:
    """doSteps ``method`` needs for an RMS error of ``target``: log-log interpolation between
    its two bounded points that bracket the target (None when none do)."""
    mine = sorted((p["rms_theta"], p["do_steps"]) for p in points
                  if p["method"] == method and p.get("bounded"))
    for (e1, w1), (e2, w2) in itertools.pairwise(mine):
        if e1 <= target <= e2 and e1 < e2:
            f = (np.log(target) - np.log(e1)) / (np.log(e2) - np.log(e1))
            return float(np.exp(np.log(w1) + f * (np.log(w2) - np.log(w1))))
    return next((float(w) for e, w in mine if e == target), None)


def fixed_work_at(points: list[dict], target: float) -> float | None:
    """doSteps fixed Gauss-Seidel needs for an RMS error of ``target`` (log-log interpolation
    between the two fixed steps that bracket it; None outside their range)."""
    return work_at(points, "fixed gauss-seidel", target)


def equal_error_ratios(result: dict, methods=("adaptive prediction", "libcosim ecco",
                                             "schedule moves")) -> str:
    """Per case and point of ``methods``: its error, doSteps, and doSteps over fixed
    Gauss-Seidel's at the same error (< 1: fewer doSteps than the fixed step)."""
    lines = ["| case | method (setting) | RMS theta [rad] | doSteps | fixed GS at that error | ratio |",
             "|---|---|---|---|---|---|"]
    for case, points in result["cases"].items():
        for p in points:
            if p["method"] not in methods:
                continue
            if not p.get("bounded"):
                lines.append(f"| {case} | {p['method']} ({p['setting']:g}) | unbounded | | | |")
                continue
            fixed = fixed_work_at(points, p["rms_theta"])
            ratio = f"{p['do_steps'] / fixed:.2f}" if fixed else "out of range"
            fixed_text = f"{fixed:,.0f}" if fixed else ""
            setting = f"{p['setting']:g}" + (f" / {p['rest_step']:g}" if "rest_step" in p else "")
            lines.append(f"| {case} | {p['method']} ({setting}) | {p['rms_theta']:.3g} | "
                         f"{p['do_steps']:,} | {fixed_text} | {ratio} |")
    return "\n".join(lines)


def equal_error_table(result: dict, reference_step: float = 1e-3) -> str:
    """Per case: the doSteps every method needs at the error of fixed Gauss-Seidel at 1 ms."""
    methods = ["fixed gauss-seidel", "adaptive prediction", "fixed jacobi",
               "fixed gauss-seidel K=1", "adaptive doubling",
               "adaptive extrapolation", "adaptive doubling K=1", "schedule gauss-seidel",
               "schedule moves",
               "libcosim fixed", "libcosim ecco"]
    ran = {p["method"] for points in result["cases"].values() for p in points}
    methods = [m for m in methods if m in ran]
    lines = ["| case | RMS theta of fixed GS 1 ms [rad] | " + " | ".join(methods) + " |",
             "|---" * (len(methods) + 2) + "|"]
    for case, points in result["cases"].items():
        anchor = next((p for p in points if p["method"] == "fixed gauss-seidel"
                       and p["setting"] == reference_step and p.get("bounded")), None)
        if anchor is None:
            continue
        target = anchor["rms_theta"]
        cells = []
        for method in methods:
            work = work_at(points, method, target)
            cells.append(f"{work:.3g}" if work is not None else "out of range")
        lines.append(f"| {case} | {target:.3g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(result: dict) -> str:
    lines = []
    for case, points in result["cases"].items():
        lines += [f"### {case}", "", "| method | setting | RMS theta [rad] | doSteps | rejected | "
                  "wall [s] | best fixed at that error: doSteps |", "|---|---|---|---|---|---|---|"]
        for p in points:
            if not p.get("bounded"):
                lines.append(f"| {p['method']} | {p['setting']:g} | unbounded | | | | |")
                continue
            best = best_fixed_at(points, p["rms_theta"])
            best_text = f"{best['do_steps']} ({best['method']} {best['setting']:g})" if best else "none"
            lines.append(f"| {p['method']} | {p['setting']:g} | {p['rms_theta']:.3g} | "
                         f"{p['do_steps']} | {p.get('rejected', '')} | {p['wall']:.2f} | {best_text} |")
        lines.append("")
    lines += ["### doSteps at the error of fixed Gauss-Seidel at 1 ms", "", equal_error_table(result),
              "", "### doSteps over fixed Gauss-Seidel's at equal error", "",
              equal_error_ratios(result)]
    return "\n".join(lines)


def _parameter(text: str) -> tuple[str, int | float]:
    name, _, value = text.partition("=")
    try:
        return name, int(value) if value.strip().lstrip("+-").isdigit() else float(value)
    except ValueError:
        raise SystemExit(f"--set {text!r}: expected NAME=NUMBER, e.g. controller.reading=2") from None


def main(argv: list[str] | None = None) -> int:
    global CORE, STOP
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--cases", nargs="*", choices=sorted(CASES),
                        help=f"default: {' '.join(DEFAULT_CASES)}")
    parser.add_argument("--all-methods", action="store_true",
                        help="also Jacobi, K = 1, the other estimates, schedules, libcosim fixed")
    parser.add_argument("--stop", type=float, default=STOP, help=f"seconds (default {STOP:g})")
    parser.add_argument("--core", choices=("auto", "python"), default=CORE,
                        help="the adaptive runs' stepping core (default auto: compiled where it can)")
    parser.add_argument("--integrations", type=int,
                        help="the prediction estimate's weight exponent "
                             "(flexcosim.master.step_control.INTEGRATIONS; default: the module's)")
    parser.add_argument("--where", choices=sorted(CASES),
                        help="only: where the error of one case arises, per --window s")
    parser.add_argument("--window", type=float, default=0.5, help="seconds (default 0.5)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a parameter of every run of ours, e.g. controller.reading=2 (the "
                             "continuous reading); libcosim's runs are then left out")
    args = parser.parse_args(argv)
    STOP, CORE = args.stop, args.core
    PARAMETERS.update(_parameter(text) for text in args.set)
    if args.integrations is not None:
        from flexcosim.master import step_control

        step_control.INTEGRATIONS = args.integrations
    (HERE / "results").mkdir(exist_ok=True)
    if args.where:
        rows = where_error_arises(Path(args.build) / "ssp" / "native" / f"{CASES[args.where]}.ssp",
                                  args.window)
        (HERE / "results" / f"work_precision-where-{args.where}.json").write_text(json.dumps(rows))
        for name, values in rows.items():
            print(f"{name:20s} " + " ".join(f"{v:.2g}" for v in values))
        return 0
    result = run(Path(args.build), args.cases, args.all_methods)
    (HERE / "results" / "work_precision.json").write_text(json.dumps(result, indent=2))
    print(report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
