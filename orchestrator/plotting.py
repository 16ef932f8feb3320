"""Figures from recorded results (matplotlib, Agg backend, files only, no windows).

Imported only when plotting, so runs and studies do not pay for matplotlib.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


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
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_LAW_COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red", 5: "tab:purple"}


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def paper_figures(result, out: Path) -> list[Path]:
    """The paper's Figs. 3-7 (Example 1) or 8-12 (Example 2), and a tip-deflection figure.

    ``result`` is an orchestrator.paper.ExampleResult. One file per figure, named
    ``example<N>-fig<K>-<what>.png`` after the paper's numbering.
    """
    plt = _pyplot()
    n = result.example
    numbers = {1: {"angle": 3, "error": 4, "control": 5, "sliding": 6, "observer": 7},
               2: {"angle": 8, "error": 9, "control": 10, "sliding": 12, "observer": 11}}[n]
    out = Path(out)
    paths = []
    runs = result.runs

    fig, axis = plt.subplots(figsize=(9, 4))
    axis.plot(runs[0].data["time"], runs[0].data["reference.r"], "k--", label="reference r = sin t")
    for run in runs:
        axis.plot(run.data["time"], run.data["plant.theta"], color=_LAW_COLORS[run.law],
                  label=run.name, linewidth=1.0)
    axis.set(xlabel="time [s]", ylabel="hub angle x1 = theta [rad]",
             title=f"Example {n}: state trajectory of x1 (paper Fig. {numbers['angle']})")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    paths.append(_save(fig, out / f"example{n}-fig{numbers['angle']}-hub-angle.png"))

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for run in runs:
        t, e = run.data["time"], run.data["controller.e"]
        top.plot(t, e, color=_LAW_COLORS[run.law], label=run.name, linewidth=1.0)
        bottom.semilogy(t, np.maximum(np.abs(e), 1e-12), color=_LAW_COLORS[run.law], linewidth=0.8)
    top.set(ylabel="e = theta - r [rad]",
            title=f"Example {n}: tracking error (paper Fig. {numbers['error']})")
    top.legend(fontsize=8)
    bottom.set(xlabel="time [s]", ylabel="|e| [rad] (log)")
    for axis in (top, bottom):
        axis.grid(alpha=0.3)
    paths.append(_save(fig, out / f"example{n}-fig{numbers['error']}-tracking-error.png"))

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
    paths.append(_save(fig, out / f"example{n}-fig{numbers['control']}-control.png"))

    sliding = [run for run in runs if run.law in (1, 2, 3)]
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
    paths.append(_save(fig, out / f"example{n}-fig{numbers['sliding']}-sliding.png"))

    fig, axis = plt.subplots(figsize=(9, 4))
    for run in runs:
        axis.plot(run.data["time"], run.data["controller.Omega_hat"] - run.data["plant.Omega"],
                  color=_LAW_COLORS[run.law], label=run.name, linewidth=0.8)
    axis.set(xlabel="time [s]", ylabel="Omega_hat - Omega [rad/s2]",
             title=f"Example {n}: disturbance estimation error (paper Fig. {numbers['observer']})")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    paths.append(_save(fig, out / f"example{n}-fig{numbers['observer']}-observer-error.png"))

    fig, axis = plt.subplots(figsize=(9, 4))
    for run in runs:
        axis.plot(run.data["time"], 1e3 * run.data["plant.tip_deflection"],
                  color=_LAW_COLORS[run.law], label=run.name, linewidth=0.8)
    axis.set(xlabel="time [s]", ylabel="tip deflection w(L) [mm]",
             title=f"Example {n}: elastic tip deflection (not in the paper)")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    paths.append(_save(fig, out / f"example{n}-tip-deflection.png"))
    return paths
