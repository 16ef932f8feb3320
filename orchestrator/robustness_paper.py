"""The robustness section of ``flexcosim paper``: maps of laws 1-4 and of the robust variants.

Theorem 1 of the paper claims every closed-loop signal bounded under parametric uncertainty,
disturbances and unknown input saturation. :func:`robustness_section` maps one example over
the axes of :data:`PAPER_AXES`, one at a time around the example's nominal point, writes the
maps (orchestrator.robustness, figures of orchestrator.robustness_plot) into ``out`` and
returns the rows the claims table gains, each with the measured boundary (docs/robustness.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from orchestrator.robustness import (
    RobustnessConfig,
    RobustnessResult,
    parse_axis,
    parse_scale,
    run_robustness,
    step_axis,
    write_results,
)

#: The axes of the paper's maps: payload, actuator and disturbance scale (both bounds, both
#: terms together), macro step, reference amplitude and frequency, initial hub angle.
PAPER_AXES = (
    ("axis", "plant.m_tip=0:0.2:5"),
    ("scale", "actuator=plant.tau_min,plant.tau_max:0.1:1:5"),
    ("scale", "disturbance=plant.d_cos,plant.d_sin:1:300:5"),
    ("steps", "0.001 0.005 0.01 0.02 0.05"),
    ("axis", "reference.amplitude=0.1:1.5:5"),
    ("axis", "reference.omega=0.5:4:5"),
    ("axis", "plant.theta0=-3:5:5"),
)

#: Archive names of the maps, in the order of the figures' lines.
PAPER_VARIANTS = ("atsmc", "cf-atsmc", "astsmc", "ladrc", "atsmc-robust", "cf-atsmc-robust")

#: Boundaries located to this fraction of each axis span (of its log span when log-spaced).
PAPER_RESOLUTION = 0.05


def paper_axes() -> list:
    """The Axis objects of PAPER_AXES."""
    parsers = {"axis": parse_axis, "scale": parse_scale,
               "steps": lambda text: step_axis([float(h) for h in text.split()])}
    return [parsers[kind](text) for kind, text in PAPER_AXES]


def robustness_section(example: int, build: Path, out: Path, executor=None,
                       workers: int | None = None,
                       progress: Callable[[float], None] | None = None,
                       native: bool = False, stop_time: float | None = None,
                       resolution: float = PAPER_RESOLUTION) -> tuple[list[Path], Any]:
    """Map example ``example`` for every variant into ``out`` (resumable from its runs.jsonl).

    ``native``: the archives of BUILD/ssp/native (the compiled FMUs, same results);
    ``stop_time``: default the archives'. Returns (written paths, the
    orchestrator.paper.RobustnessRows of the claims table: Claim rows for Theorem 1's
    boundedness, robustness to unknown saturation and to parametric uncertainty, and every
    law's bounded intervals).
    """
    from orchestrator.robustness_plot import robustness_figures

    folder = build / "ssp" / "native" if native else build / "ssp"
    archives = [folder / f"example{example}-{name}.ssp" for name in PAPER_VARIANTS]
    missing = [str(p) for p in archives if not p.exists()]
    if missing:
        raise FileNotFoundError(f"{missing[0]}: run `flexcosim build` first")
    from orchestrator.paper import RobustnessRows

    config = RobustnessConfig(archives, paper_axes(), stop_time=stop_time, resolution=resolution)
    result = run_robustness(config, out=out, executor=executor, workers=workers,
                            progress=progress)
    claims = robustness_claims(result, example)
    paths = write_results(result, out) + robustness_figures(result, out)
    rows = RobustnessRows(claims, [a["name"] for a in result.config["axes"]],
                          law_intervals(result, example))
    return [*paths, write_summary(result, claims, example, out / "robustness.md")], rows


def law_intervals(result: RobustnessResult, example: int) -> dict[str, dict[str, str]]:
    """{archive suffix (atsmc, cf-atsmc, ...): {axis: bounded interval}} of every mapped archive."""
    prefix = f"example{example}-"
    archives = dict.fromkeys(row["archive"] for row in result.boundaries)
    return {archive.removeprefix(prefix): {axis["name"]: _interval(result.boundary(archive, axis["name"]))
                                           for axis in result.config["axes"]} for archive in archives}


def write_summary(result: RobustnessResult, claims: list, example: int, path: Path) -> Path:
    """robustness.md: the claims rows and the bounded interval of every archive and axis."""
    from orchestrator.files import write_atomically

    lines = [f"# Example {example}: robustness maps", "",
             "Bounded interval around the nominal point per archive and axis (docs/robustness.md"
             "#verdicts; boundaries to "
             f"{100 * result.config['resolution']:g} % of each axis span).", "",
             *boundaries_table(result), "", "## The paper's boundedness claims, measured", "",
             "| claim | holds here | evidence |", "|---|---|---|",
             *[f"| {c.claim} | {'yes' if c.holds else 'no'} | {c.evidence} |" for c in claims]]
    return write_atomically(path, ("\n".join(lines) + "\n").encode("utf-8"))


def _interval(row: dict[str, Any]) -> str:
    if not row["nominal_bounded"]:
        return "diverged at nominal"
    ends = [f"{row[side]:.3g}" + ("" if row[f"{side}_diverged"] is not None else " (end)")
            for side in ("lower", "upper")]
    return f"[{ends[0]}, {ends[1]}]"


def _whole(row: dict[str, Any]) -> bool:
    """Bounded over the whole tested range."""
    return (row["nominal_bounded"] and row["lower_diverged"] is None
            and row["upper_diverged"] is None and row["islands"] == 0)


def _evidence(result: RobustnessResult, example: int, axes: list[str]) -> str:
    parts = []
    for law in ("atsmc", "cf-atsmc"):
        archive = f"example{example}-{law}"
        intervals = [f"{axis} {_interval(result.boundary(archive, axis))}" for axis in axes]
        parts.append(f"law {1 if law == 'atsmc' else 2}: " + "; ".join(intervals))
    return " / ".join(parts)


def robustness_claims(result: RobustnessResult, example: int) -> list:
    """The claims table's rows for Theorem 1, measured on the paper variants (laws 1, 2)."""
    from orchestrator.paper import Claim

    def holds(axes: list[str]) -> bool:
        return all(_whole(result.boundary(f"example{example}-{law}", axis))
                   for law in ("atsmc", "cf-atsmc") for axis in axes)

    every = [a["name"] for a in result.config["axes"]]
    saturation = ["actuator"]
    parametric = ["plant.m_tip", "disturbance"]
    return [
        Claim("Theorem 1: all closed-loop signals stay bounded (laws 1 and 2, every axis)",
              holds(every), _evidence(result, example, every)),
        Claim("robust to the unknown input saturation (actuator bounds scaled 0.1-1)",
              holds(saturation), _evidence(result, example, saturation)),
        Claim("robust to parametric uncertainty (tip payload 0-0.2 kg, disturbance 1-300 x)",
              holds(parametric), _evidence(result, example, parametric)),
    ]


def boundaries_table(result: RobustnessResult) -> list[str]:
    """Markdown lines: bounded interval of every archive (rows) on every axis (columns)."""
    axes = [a["name"] for a in result.config["axes"]]
    archives = list(dict.fromkeys(r["archive"] for r in result.boundaries))
    lines = ["| archive | " + " | ".join(axes) + " |", "|---|" + "---|" * len(axes)]
    for archive in archives:
        cells = [_interval(result.boundary(archive, axis)) for axis in axes]
        lines.append(f"| {archive} | " + " | ".join(cells) + " |")
    return lines


def nominal_rms(result: RobustnessResult, archive: str) -> float:
    """RMS e of an archive at its nominal point (the nominal grid run of its first axis)."""
    axis = result.config["axes"][0]["name"]
    nominal = result.boundary(archive, axis)["nominal"]
    for row in result.runs:
        if (row["archive"], row["axis"], row["phase"], row["value"]) == (archive, axis, "grid",
                                                                          nominal):
            return row["rms_e"]
    return math.nan
