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
