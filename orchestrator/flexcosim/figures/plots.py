"""Figures from recorded results (matplotlib, Agg backend, files only, no windows).

Imported only when plotting, so runs and studies do not pay for matplotlib.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flexcosim.figures.sweep_curves import curves_figure

if TYPE_CHECKING:
    from flexcosim.master.adaptive import StepLog


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Panels of the run plot: (title, y label, [(column, label, style)]).
RUN_PANELS = [
    ("Hub angle", "rad", [("plant.theta", "theta", "-"), ("reference.r", "r", "--"),
                          ("plant.tip_angle", "tip angle", ":")]),
    ("Tracking error", "rad", [("controller.e", "e = y - r", "-")]),
    ("Torque", "N.m", [("controller.u", "u (commanded)", "-"),
                       ("plant.tau_applied", "tau_applied", "--")]),
    ("Tip deflection", "mm", [("plant.tip_deflection", "w(L)", "-")]),
    ("Disturbance estimate", "rad/s2", [("plant.Omega", "Omega", "-"),
                                        ("controller.Omega_hat", "Omega_hat", "--")]),
]


def plot_run(data: np.ndarray, path: str | Path, title: str = "") -> Path:
    """The main signals of one run, one panel each; falls back to the first six columns."""
    plt = _pyplot()
    names = set(data.dtype.names)
    panels = [p for p in RUN_PANELS if any(c in names for c, _, _ in p[2])]
    if not panels:
        panels = [(n, "", [(n, n, "-")]) for n in data.dtype.names[1:7]]
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.2 * len(panels) + 0.6), sharex=True,
                             squeeze=False)
    for axis, (panel_title, unit, curves) in zip(axes[:, 0], panels):
        for column, label, style in curves:
            if column in names:
                values = data[column] * (1e3 if unit == "mm" else 1.0)
                axis.plot(data["time"], values, style, label=label, linewidth=1.0)
        axis.set_ylabel(f"{panel_title}\n[{unit}]" if unit else panel_title, fontsize=8)
        axis.grid(alpha=0.3)
        if len(curves) > 1:
            axis.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


_LAW_COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red", 5: "tab:purple"}


def _save(fig, path: Path) -> Path:
    """Lay out, write (its folder created) and close a figure; its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def paper_figures(result, numbers: dict[str, int], out: Path) -> list[Path]:
    """The paper's Figs. 3-7 (Example 1) or 8-12 (Example 2), and a tip-deflection figure.

    ``result`` is an flexcosim.paper.examples.ExampleResult, ``numbers`` the paper's figure
    number of each panel (flexcosim.paper.examples.FIGURES). One file per figure, named
    ``example<N>-fig<K>-<what>.png`` after the paper's numbering.
    """
    figures = (_hub_angle_figure, _tracking_error_figure, _control_figure, _sliding_figure,
               _observer_error_figure, _tip_deflection_figure)
    return [figure(result, numbers, Path(out)) for figure in figures]


def _hub_angle_figure(result, numbers: dict[str, int], out: Path) -> Path:
    plt, n, runs = _pyplot(), result.example, result.runs
    fig, axis = plt.subplots(figsize=(9, 4))
    axis.plot(runs[0].data["time"], runs[0].data["reference.r"], "k--", label="reference r = sin t")
    for run in runs:
        axis.plot(run.data["time"], run.data["plant.theta"], color=_LAW_COLORS[run.law],
                  label=run.name, linewidth=1.0)
    axis.set(xlabel="time [s]", ylabel="hub angle x1 = theta [rad]",
             title=f"Example {n}: state trajectory of x1 (paper Fig. {numbers['angle']})")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    return _save(fig, out / f"example{n}-fig{numbers['angle']}-hub-angle.png")


def _tracking_error_figure(result, numbers: dict[str, int], out: Path) -> Path:
    plt, n = _pyplot(), result.example
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for run in result.runs:
        t, e = run.data["time"], run.data["controller.e"]
        top.plot(t, e, color=_LAW_COLORS[run.law], label=run.name, linewidth=1.0)
        bottom.semilogy(t, np.maximum(np.abs(e), 1e-12), color=_LAW_COLORS[run.law], linewidth=0.8)
    top.set(ylabel="e = theta - r [rad]",
            title=f"Example {n}: tracking error (paper Fig. {numbers['error']})")
    top.legend(fontsize=8)
    bottom.set(xlabel="time [s]", ylabel="|e| [rad] (log)")
    for axis in (top, bottom):
        axis.grid(alpha=0.3)
    return _save(fig, out / f"example{n}-fig{numbers['error']}-tracking-error.png")


def _control_figure(result, numbers: dict[str, int], out: Path) -> Path:
    plt, n, runs = _pyplot(), result.example, result.runs
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 2.0 * len(runs) + 0.8), sharex=True,
                             squeeze=False)
    for axis, run in zip(axes[:, 0], runs):
        t = run.data["time"]
        axis.plot(t, run.data["controller.u"], color=_LAW_COLORS[run.law], linewidth=0.6,
                  label="u commanded")
        axis.plot(t, run.data["plant.tau_applied"], "k", linewidth=0.5, alpha=0.6,
                  label="tau_applied")
        for bound in (result.tau_min, result.tau_max):
            axis.axhline(bound, color="gray", linestyle="--", linewidth=0.8)
        axis.set_ylabel("torque [N.m]", fontsize=8)
        axis.set_title(run.name, fontsize=9)
        axis.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"Example {n}: control signals, saturation bounds dashed "
                 f"(paper Fig. {numbers['control']})")
    return _save(fig, out / f"example{n}-fig{numbers['control']}-control.png")


def _sliding_figure(result, numbers: dict[str, int], out: Path) -> Path:
    plt, n = _pyplot(), result.example
    sliding = [run for run in result.runs if run.law in (1, 2, 3)]
    fig, axes = plt.subplots(len(sliding), 1, figsize=(9, 2.0 * len(sliding) + 0.8), sharex=True,
                             squeeze=False)
    for axis, run in zip(axes[:, 0], sliding):
        axis.plot(run.data["time"], run.data["controller.s"], color=_LAW_COLORS[run.law],
                  linewidth=0.8)
        axis.set_ylabel("s", fontsize=8)
        axis.set_title(run.name, fontsize=9)
        axis.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"Example {n}: sliding variables (paper Fig. {numbers['sliding']})")
    return _save(fig, out / f"example{n}-fig{numbers['sliding']}-sliding.png")


def _observer_error_figure(result, numbers: dict[str, int], out: Path) -> Path:
    plt, n = _pyplot(), result.example
    fig, axis = plt.subplots(figsize=(9, 4))
    for run in result.runs:
        axis.plot(run.data["time"], run.data["controller.Omega_hat"] - run.data["plant.Omega"],
                  color=_LAW_COLORS[run.law], label=run.name, linewidth=0.8)
    axis.set(xlabel="time [s]", ylabel="Omega_hat - Omega [rad/s2]",
             title=f"Example {n}: disturbance estimation error (paper Fig. {numbers['observer']})")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    return _save(fig, out / f"example{n}-fig{numbers['observer']}-observer-error.png")


def _tip_deflection_figure(result, numbers: dict[str, int], out: Path) -> Path:
    plt, n = _pyplot(), result.example
    fig, axis = plt.subplots(figsize=(9, 4))
    for run in result.runs:
        axis.plot(run.data["time"], 1e3 * run.data["plant.tip_deflection"],
                  color=_LAW_COLORS[run.law], label=run.name, linewidth=0.8)
    axis.set(xlabel="time [s]", ylabel="tip deflection w(L) [mm]",
             title=f"Example {n}: elastic tip deflection (not in the paper)")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    return _save(fig, out / f"example{n}-tip-deflection.png")


# -- step-size studies and parameter sweeps (flexcosim.studies.step_size, .sweep) ---------------
_STUDY_STYLES = {"gauss-seidel": ("tab:blue", "o"), "jacobi": ("tab:red", "s")}


def _group_label(algorithm: str, group: float | None) -> str:
    return algorithm if group is None else f"{algorithm}, C = {group * 1e3:g} ms"


def _group_style(result, algorithm: str, group: float | None) -> tuple[str, str, str]:
    """(color, marker, line style) of one (series, controller step) group: the color is the
    algorithm's, the line the controller step's, extrapolation K > 0 darker with hollow-free
    markers of its own."""
    name, _, order = algorithm.partition(", K=")
    color, marker = _STUDY_STYLES.get(name, ("tab:gray", "^"))
    if order:
        color = {"1": {"tab:blue": "navy", "tab:red": "darkred"},
                 "2": {"tab:blue": "tab:cyan", "tab:red": "tab:orange"}}[order].get(color, color)
        marker = {"1": "D", "2": "v"}[order]
    groups = sorted({g for _, g in result.groups() if g is not None})
    styles = ["-", "--", ":", "-."]
    line = styles[groups.index(group) % len(styles)] if group is not None else "-"
    return color, marker, line


def _finite(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], dtype=float)


def study_figures(result, out: str | Path) -> list[Path]:
    """Figures of a step-size study (an flexcosim.studies.step_size.StudyResult) into ``out``.

    - study-error-vs-step.png: RMS (filled) and max (open) error against the reference of
      theta, dtheta and tip deflection against the macro step, log-log, with the slopes
      fitted over the asymptotic range (dashed, the range shaded; a series without one says
      "pre-asymptotic" and the trend of its local orders) and failed runs marked with a
      cross on the axis;
    - study-control-vs-step.png: control measures against the macro step;
    - study-wall-vs-error.png: wall time against the RMS theta error (the cost of accuracy).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return [_study_error_figure(result, out), _study_control_figure(result, out),
            _study_wall_figure(result, out)]


def _group_rows(result, algorithm: str, group: float | None) -> list[dict]:
    """The study's runs of one (algorithm, controller step) group, in their order."""
    return [r for r in result.runs if r["series"] == algorithm and r["group"] == group]


def _bounded_rows(result, algorithm: str, group: float | None) -> list[dict]:
    return [r for r in _group_rows(result, algorithm, group) if r["status"] == "ok"]


def _study_error_figure(result, out: Path) -> Path:
    signals = [("theta", "theta [rad]"), ("dtheta", "dtheta [rad/s]"),
               ("tip_deflection", "tip deflection [m]")]
    fig, axes = _pyplot().subplots(1, 3, figsize=(14, 4.4), squeeze=False)
    for axis, (name, label) in zip(axes[0], signals):
        for algorithm, group in result.groups():
            _error_curves(axis, result, algorithm, group, name)
        axis.set(xlabel="macro step H [s]", ylabel=f"error of {label}",
                 title=f"{name}: error against the reference")
        axis.grid(alpha=0.3, which="both")
        axis.legend(fontsize=7)
    fig.suptitle(f"Step-size study: filled RMS, open max, dashed fit over the asymptotic range "
                 f"(shaded), x = failed run (reference h = {result.config['reference_step']:g} s)")
    return _save(fig, out / "study-error-vs-step.png")


def _error_curves(axis, result, algorithm: str, group: float | None, name: str) -> None:
    """One group's errors of one signal: RMS and max, the fitted order, the failed runs."""
    rows = _group_rows(result, algorithm, group)
    color, marker, line = _group_style(result, algorithm, group)
    good = [r for r in rows if r["status"] == "ok"]
    h = _finite([r["step"] for r in good])
    rms = _finite([r[f"error_{name}_rms"] for r in good])
    peak = _finite([r[f"error_{name}_max"] for r in good])
    keep = np.isfinite(rms) & (rms > 0)
    fit = [o for o in result.orders if o["series"] == algorithm
           and o["controller_step"] == group and o["signal"] == name
           and o["measure"] == "rms"]
    order = fit[0]["order"] if fit else float("nan")
    verified = bool(fit) and fit[0].get("asymptotic", False)
    note = "" if verified else f", pre-asymptotic{_trend(fit)}"
    axis.loglog(h[keep], rms[keep], marker=marker, linestyle=line, color=color,
                label=f"{_group_label(algorithm, group)} RMS (p = {order:.2f}{note})")
    if verified:  # the asymptotic range, shaded in the series' color
        axis.axvspan(*fit[0]["asymptotic_range"], color=color, alpha=0.08, linewidth=0)
    axis.loglog(h[keep], peak[keep], marker=marker, linestyle="none", color=color,
                markerfacecolor="none", alpha=0.7)
    if fit and np.isfinite(order) and fit[0]["step_min"] is not None:
        span = np.array([fit[0]["step_min"], fit[0]["step_max"]])
        axis.loglog(span, 10 ** (fit[0]["intercept"] + order * np.log10(span)), "--",
                    color=color, linewidth=0.8)
    failed = [r["step"] for r in rows if r["status"] != "ok"]
    if failed:
        axis.plot(failed, [0.0] * len(failed), "x", color=color, markersize=9,
                  clip_on=False, transform=axis.get_xaxis_transform())


def _trend(fit: list[dict]) -> str:
    """", rising" and the like: the trend of a pre-asymptotic series' local orders."""
    trend = fit[0].get("trend") if fit else None
    return f", {trend}" if trend else ""


def _study_control_figure(result, out: Path) -> Path:
    measures = [("rms_error", "RMS e after transient [rad]"), ("max_error", "max |e| [rad]"),
                ("max_abs_u", "max |u| [N.m]"), ("control_effort", "int u^2 dt [N2.m2.s]"),
                ("total_variation_rate", "TV(u) per s [N.m/s]"),
                ("rms_observer_error", "RMS Omega_hat - Omega [rad/s2]")]
    fig, axes = _pyplot().subplots(2, 3, figsize=(14, 7), squeeze=False)
    for axis, (name, label) in zip(axes.flat, measures):
        spread: list[float] = []
        for algorithm, group in result.groups():
            rows = _bounded_rows(result, algorithm, group)
            color, marker, line = _group_style(result, algorithm, group)
            values = _finite([r[name] for r in rows])
            h = _finite([r["step"] for r in rows])
            keep = np.isfinite(values) & (values > 0)
            axis.semilogx(h[keep], values[keep], marker=marker, linestyle=line, color=color,
                          label=_group_label(algorithm, group))
            spread.extend(values[keep])
        if spread and max(spread) > 20 * min(spread):
            axis.set_yscale("log")
        axis.set(xlabel="macro step H [s]", ylabel=label)
        axis.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Control measures (docs/controller.md) against the macro step, "
                 "bounded runs")
    return _save(fig, out / "study-control-vs-step.png")


def _study_wall_figure(result, out: Path) -> Path:
    fig, axis = _pyplot().subplots(figsize=(7.5, 5))
    for algorithm, group in result.groups():
        rows = _bounded_rows(result, algorithm, group)
        color, marker, line = _group_style(result, algorithm, group)
        error = _finite([r["error_theta_rms"] for r in rows])
        wall = _finite([r["wall_time"] for r in rows])
        keep = np.isfinite(error) & (error > 0) & np.isfinite(wall)
        axis.loglog(error[keep], wall[keep], marker=marker, linestyle=line, color=color,
                    label=_group_label(algorithm, group))
        for row, ok in zip(rows, keep):
            if ok:
                axis.annotate(f"{row['step'] * 1e3:g} ms", (row["error_theta_rms"], row["wall_time"]),
                              fontsize=6, xytext=(3, 3), textcoords="offset points")
    axis.set(xlabel="RMS error of theta against the reference [rad]", ylabel="wall time [s]",
             title="Cost of accuracy")
    axis.grid(alpha=0.3, which="both")
    axis.legend(fontsize=8)
    return _save(fig, out / "study-wall-vs-error.png")


def sweep_figures(result, out: str | Path, bins: int = 8) -> list[Path]:
    """Figures of a parameter sweep (an flexcosim.studies.sweep.SweepResult) into ``out``.

    - sweep-rms-error.png: RMS tracking error against each varied parameter (log y; failed
      runs as red crosses on the top axis);
    - sweep-converged-share.png: the share of runs that converged (bounded), in bins of each
      varied parameter, with the overall share in the title;
    - sweep-curves.png, of a grid over two parameters only: the RMS error and the control's
      total variation against the second, a line per value of the first
      (flexcosim.figures.sweep_curves).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    varied = [name for name in result.varied
              if all(isinstance(r[name], (int, float)) and not isinstance(r[name], bool)
                     for r in result.runs)]
    if not varied:
        return []
    paths = [_sweep_error_figure(result, varied, out),
             _sweep_share_figure(result, varied, out, bins)]
    curves = curves_figure(result, out) if varied == result.varied else None
    return paths if curves is None else [*paths, curves]


def _sweep_error_figure(result, varied: list[str], out: Path) -> Path:
    fig, axes = _pyplot().subplots(1, len(varied), figsize=(5 * len(varied), 4), squeeze=False)
    for axis, name in zip(axes[0], varied):
        good = [r for r in result.runs if r["status"] == "ok"]
        bad = [r for r in result.runs if r["status"] != "ok"]
        x = _finite([r[name] for r in good])
        y = _finite([r["rms_error"] for r in good])
        keep = np.isfinite(y) & (y > 0)
        axis.semilogy(x[keep], y[keep], "o", color="tab:blue", label="converged")
        if bad:
            axis.plot([r[name] for r in bad], [1.0] * len(bad), "x", color="tab:red",
                      markersize=9, clip_on=False, transform=axis.get_xaxis_transform(),
                      label="failed")
        axis.set(xlabel=name, ylabel="RMS tracking error after transient [rad]")
        axis.grid(alpha=0.3, which="both")
        axis.legend(fontsize=8)
    fig.suptitle(f"Sweep: {len(result.runs)} runs")
    return _save(fig, out / "sweep-rms-error.png")


def _sweep_share_figure(result, varied: list[str], out: Path, bins: int) -> Path:
    fig, axes = _pyplot().subplots(1, len(varied), figsize=(5 * len(varied), 3.6), squeeze=False)
    for axis, name in zip(axes[0], varied):
        _converged_share_panel(axis, result, name, bins)
    fig.suptitle(f"Share of runs that converged: {100 * result.converged_share:.0f} % overall")
    return _save(fig, out / "sweep-converged-share.png")


def _converged_share_panel(axis, result, name: str, bins: int) -> None:
    """The share of bounded runs in ``bins`` equal bins of parameter ``name``, with counts."""
    x = _finite([r[name] for r in result.runs])
    ok = np.array([r["status"] == "ok" for r in result.runs])
    low, high = np.nanmin(x), np.nanmax(x)
    edges = np.linspace(low, high, bins + 1) if high > low else np.array([low - 0.5, low + 0.5])
    index = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    counts = np.bincount(index, minlength=len(edges) - 1)
    good = np.bincount(index, weights=ok.astype(float), minlength=len(edges) - 1)
    share = np.divide(good, counts, out=np.full(len(counts), np.nan), where=counts > 0)
    axis.bar(0.5 * (edges[:-1] + edges[1:]), share, width=np.diff(edges) * 0.9,
             color="tab:green")
    for centre, value, count in zip(0.5 * (edges[:-1] + edges[1:]), share, counts):
        if count:
            axis.annotate(f"n={count}", (centre, value), fontsize=6, ha="center",
                          xytext=(0, 2), textcoords="offset points")
    axis.set(xlabel=name, ylabel="share converged", ylim=(0, 1.1))
    axis.grid(alpha=0.3)


# -- adaptive runs (flexcosim.master.step_log) ------------------------------------------------
def plot_step_sizes(log: StepLog, data: np.ndarray, path: Path, title: str = "") -> Path:
    """Step size over time of an adaptive run (accepted and rejected attempts marked), above
    the controller's sliding variable ``s`` and torque ``u``, so that the law's switching can be
    seen where the steps shrink (docs/cosimulation.md, "Adaptive macro step")."""

    plt = _pyplot()
    start, step = np.asarray(log.start), np.asarray(log.length)
    ok = np.asarray(log.accepted, dtype=bool)
    signals = [c for c in ("controller.s", "controller.u") if c in (data.dtype.names or ())]
    fig, axes = plt.subplots(1 + len(signals), 1, figsize=(9, 2.4 * (1 + len(signals)) + 0.6),
                             sharex=True, squeeze=False)
    top = axes[0, 0]
    top.semilogy(start[ok], step[ok], ".", markersize=2, label="accepted")
    if (~ok).any():
        top.semilogy(start[~ok], step[~ok], "x", color="tab:red", markersize=3, label="rejected")
    top.set_ylabel("macro step [s]", fontsize=8)
    top.legend(fontsize=7, loc="upper right")
    top.grid(alpha=0.3, which="both")
    for axis, column in zip(axes[1:, 0], signals):
        axis.plot(data["time"], data[column], linewidth=0.8)
        axis.set_ylabel(column, fontsize=8)
        axis.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{title}: {log.n_accepted} accepted, {log.n_rejected} rejected, "
                 f"{log.do_steps} doSteps ({log.estimate})")
    return _save(fig, path)
