"""Figures of robustness maps (matplotlib, imported only here).

Per axis: RMS e against the value, one line per archive, everything outside its bounded bands
shaded in its colour and its diverged runs marked at the top. One chart of every archive's
bounded bands per axis (log-spaced axes on a log scale). See docs/robustness.md.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from flexcosim.studies.robustness_axes import Axis, bands


def _figure_name(axis: str) -> str:
    return "robustness-" + "".join(c if c.isalnum() else "-" for c in axis) + ".png"


def archive_bands(result, archive: str, axis: dict[str, Any]) -> list[dict[str, Any]]:
    """Every bounded band of an archive on an axis, from its runs (robustness_axes.bands)."""

    line = Axis(axis["name"], axis.get("kind", "parameter"), (), axis["low"], axis["high"],
                integer=bool(axis.get("integer", False)))
    rows = [r for r in result.runs if r["archive"] == archive and r["axis"] == axis["name"]]
    return bands(line, [r["value"] for r in rows], [r["verdict"] == "bounded" for r in rows])


def _finite(value: Any) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


def axis_figure(result, axis: dict[str, Any], path: Path) -> Path:
    """RMS e against the axis value, one line per archive, diverged regions marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, plot = plt.subplots(figsize=(7.0, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    archives = list(dict.fromkeys(r["archive"] for r in result.runs))
    ceiling = max([r["rms_e"] for r in result.runs if r["axis"] == axis["name"]
                   and r["verdict"] == "bounded" and _finite(r["rms_e"]) and r["rms_e"] > 0]
                  or [1.0]) * 3.0
    for index, archive in enumerate(archives):
        colour = colours[index % len(colours)]
        # a log axis cannot draw a nominal value <= 0 (an exact encoder: 0 counts)
        rows = sorted((r for r in result.runs if r["archive"] == archive
                       and r["axis"] == axis["name"] and (r["value"] > 0 or not axis["geometric"])),
                      key=lambda r: r["value"])
        # the line breaks at diverged runs (nan), so an island stands alone
        shown = [r["rms_e"] if r["verdict"] == "bounded" and _finite(r["rms_e"]) and r["rms_e"] > 0
                 else math.nan for r in rows]
        plot.plot([r["value"] for r in rows], shown, "o-", ms=3, color=colour, label=archive)
        bad = [r["value"] for r in rows if r["verdict"] == "diverged"]
        plot.plot(bad, [ceiling] * len(bad), "x", color=colour, ms=6)
        _shade(plot, archive_bands(result, archive, axis), axis, colour)
    if axis["geometric"]:
        plot.set_xscale("log")
    if axis.get("integer") and not axis["geometric"]:
        from matplotlib.ticker import MaxNLocator

        plot.xaxis.set_major_locator(MaxNLocator(integer=True))
    plot.set_yscale("log")
    plot.set_xlabel(axis["name"] + (" (factor)" if axis["kind"] == "scale" else
                                    " [s]" if axis["kind"] == "step" else ""))
    plot.set_ylabel("RMS e over the final window [rad]")
    plot.set_title(f"{axis['name']}{' (log)' if axis['geometric'] else ''}: x = diverged, "
                   "shaded = outside the bounded bands", fontsize=9)
    plot.grid(True, which="both", alpha=0.3)
    plot.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _shade(plot, found: list[dict[str, Any]], axis: dict[str, Any], colour: str) -> None:
    """Shade the tested range outside an archive's bounded bands."""
    edges = [axis["low"]]
    for band in found:
        edges += [band["lower"], band["upper"]]
    edges.append(axis["high"])
    for start, end in zip(edges[::2], edges[1::2]):
        if end > start:
            plot.axvspan(start, end, color=colour, alpha=0.08)


def interval_figure(result, path: Path) -> Path:
    """Each archive's bounded interval per axis, as a fraction of the tested range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = result.config["axes"]
    archives = list(dict.fromkeys(r["archive"] for r in result.boundaries))
    figure, plots = plt.subplots(len(axes), 1, figsize=(7.5, 0.9 + 0.35 * len(archives) * len(axes)),
                                 squeeze=False)
    for plot, axis in zip(plots[:, 0], axes):
        for row_index, archive in enumerate(archives):
            row = result.boundary(archive, axis["name"])
            for band in archive_bands(result, archive, axis):
                plot.plot([band["lower"], band["upper"]], [row_index, row_index], lw=5,
                          color="tab:green", solid_capstyle="butt")
            plot.plot([row["nominal"]], [row_index], "k|", ms=10)
        plot.set_xlim(axis["low"], axis["high"])
        if axis["geometric"]:
            plot.set_xscale("log")
        plot.set_yticks(range(len(archives)), archives, fontsize=7)
        plot.set_ylim(-0.6, len(archives) - 0.4)
        plot.set_title(f"{axis['name']}{' (log)' if axis['geometric'] else ''}: bounded bands "
                       "(green), nominal (|)", fontsize=8)
        plot.tick_params(axis="x", which="both", labelsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def robustness_figures(result, out: Path) -> list[Path]:
    """Every figure of a map into ``out``: one per axis and the interval chart."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [axis_figure(result, axis, out / _figure_name(axis["name"]))
             for axis in result.config["axes"]]
    paths.append(interval_figure(result, out / "robustness-intervals.png"))
    return paths
