"""The robustness section of ``flexcosim paper``: maps of laws 1-4 and of the robust variants.

Theorem 1 of the paper claims every closed-loop signal bounded under parametric uncertainty,
disturbances and unknown input saturation. :func:`robustness_section` maps one example over
the axes of :data:`PAPER_AXES`, one at a time around the example's nominal point, and over
:data:`PAPER_COMBINED` together, under each coupling scheme of :data:`PAPER_ALGORITHMS`; it
writes the maps (flexcosim.studies.robustness, figures of flexcosim.figures.robustness) into
``out/<scheme>`` and returns the rows the claims table gains, each with the measured
boundaries (docs/robustness.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flexcosim.figures.robustness import robustness_figures
from flexcosim.files import write_atomically
from flexcosim.paper.examples import Claim, RobustnessRows
from flexcosim.runs.executor import LocalExecutor
from flexcosim.studies.robustness import (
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
    ("scale", "actuator=plant.tau_min,plant.tau_max:0.1:1:11"),  # 0.398 in law 1's diverged 0.397-0.421
    ("scale", "disturbance=plant.d_cos,plant.d_sin:1:300:5"),
    ("steps", "0.001 0.005 0.01 0.02 0.05"),
    ("axis", "reference.amplitude=0.1:1.5:5"),
    ("axis", "reference.omega=0.5:4:5"),
    ("axis", "plant.theta0=-3:5:5"),
    ("axis", "controller.x1_hat0_error=-1:1:5"),
)

#: The coupling schemes mapped: our master's default and the scheme of every other host.
PAPER_ALGORITHMS = ("gauss-seidel", "jacobi")

#: The combined mode: these axes together, at their corners and at this many Halton points.
PAPER_COMBINED = (("plant.m_tip", "actuator", "step"), 12)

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
                       resolution: float = PAPER_RESOLUTION,
                       algorithms: tuple[str, ...] = PAPER_ALGORITHMS,
                       combined: int = PAPER_COMBINED[1],
                       axes: list | None = None,
                       replace: dict[str, Any] | None = None) -> tuple[list[Path], Any]:
    """Map example ``example`` for every variant and scheme into ``out``/<scheme> (resumable
    from its runs.jsonl), the summary into ``out``/robustness.md.

    ``native``: the archives of BUILD/ssp/native (the compiled FMUs, same results);
    ``stop_time``: default the archives'; ``combined``: Halton points of the combined mode
    (0: off); ``axes``: default paper_axes(); ``replace``: components replaced in every
    run (flexcosim.runs.replacements), the axes on a replaced component's variables left out
    (they are the archive's component's, e.g. the observer's start error). Returns (written paths, the
    flexcosim.paper.examples.RobustnessRows of the claims table: Claim rows for Theorem 1's
    boundedness, robustness to unknown saturation and to parametric uncertainty per scheme,
    and every law's bounded intervals per scheme).
    """
    if executor is None:  # one pool for both schemes' maps: its workers start once
        with LocalExecutor(workers) as own:
            return robustness_section(example, build, out, own, workers, progress, native,
                                      stop_time, resolution, algorithms, combined, axes, replace)

    folder = build / "ssp" / "native" if native else build / "ssp"
    archives = [folder / f"example{example}-{name}.ssp" for name in PAPER_VARIANTS]
    missing = [str(p) for p in archives if not p.exists()]
    if missing:
        raise FileNotFoundError(f"{missing[0]}: run `flexcosim build` first")
    replaced = set(replace or {})
    axes = [axis for axis in axes or paper_axes()
            if not replaced & {reference.partition(".")[0] for reference in axis.references}]
    paths: list[Path] = []
    results: dict[str, RobustnessResult] = {}
    for index, algorithm in enumerate(algorithms):
        def part(fraction: float, index: int = index) -> None:
            if progress is not None:
                progress((index + fraction) / len(algorithms))

        config = RobustnessConfig(archives, axes, stop_time=stop_time,
                                  resolution=resolution, algorithm=algorithm,
                                  combined=combined,
                                  combined_axes=list(PAPER_COMBINED[0]) if combined else None,
                                  replace=dict(replace or {}))
        result = run_robustness(config, out=out / algorithm, executor=executor,
                                workers=workers, progress=part)
        results[algorithm] = result
        paths += write_results(result, out / algorithm) + robustness_figures(result, out / algorithm)
    claims = [claim for algorithm, result in results.items()
              for claim in robustness_claims(result, example, algorithm)]
    axes, intervals = [], {}
    for algorithm, result in results.items():
        label = "" if algorithm == algorithms[0] else f" ({algorithm})"
        axes += [a["name"] + label for a in result.config["axes"]]
        for suffix, cells in law_intervals(result, example).items():
            intervals.setdefault(suffix, {}).update({k + label: v for k, v in cells.items()})
    rows = RobustnessRows(claims, axes, intervals)
    return [*paths, write_summary(results, claims, example, out / "robustness.md")], rows


def law_intervals(result: RobustnessResult, example: int) -> dict[str, dict[str, str]]:
    """{archive suffix (atsmc, cf-atsmc, ...): {axis: bounded interval}} of every mapped archive."""
    prefix = f"example{example}-"
    archives = dict.fromkeys(row["archive"] for row in result.boundaries)
    return {archive.removeprefix(prefix): {axis["name"]: _interval(result.boundary(archive, axis["name"]))
                                           for axis in result.config["axes"]} for archive in archives}


def write_summary(results: dict[str, RobustnessResult], claims: list, example: int,
                  path: Path) -> Path:
    """robustness.md: per scheme, every archive's bounded bands per axis and the combined
    shares; then the claims rows."""

    first = next(iter(results.values()))
    lines = [f"# Example {example}: robustness maps", "",
             "Bounded interval around the nominal point per archive and axis, and every other "
             "bounded band after `+` (docs/robustness.md#verdicts; boundaries to "
             f"{100 * first.config['resolution']:g} % of each axis span, of its log span on "
             "an axis marked (log)).", ""]
    for algorithm, result in results.items():
        lines += [f"## {algorithm}", "", *boundaries_table(result), ""]
        if result.shares:
            lines += [f"Combined ({result.shares[0]['axes']}: corners and a Halton sample):", "",
                      "| archive | bounded | points |", "|---|---|---|",
                      *[f"| {share['archive']} | {share['bounded']} | {share['points']} |"
                        for share in result.shares], ""]
    lines += ["## The paper's boundedness claims, measured", "",
              "| claim | holds here | evidence |", "|---|---|---|",
              *[f"| {c.claim} | {'yes' if c.holds else 'no'} | {c.evidence} |" for c in claims]]
    return write_atomically(path, ("\n".join(lines) + "\n").encode("utf-8"))


def _interval(row: dict[str, Any]) -> str:
    """The band around the nominal point, then every other bounded band after " + "."""
    others = [band for band in row["bands"].split("; ") if band != "none"]
    if not row["nominal_bounded"]:
        return "diverged at nominal" + "".join(f" + {band}" for band in others)
    ends = [f"{row[side]:.3g}" + ("" if row[f"{side}_diverged"] is not None else " (end)")
            for side in ("lower", "upper")]
    home = f"[{ends[0]}, {ends[1]}]"
    return home + "".join(f" + {band}" for band in others if band != home)


def _whole(row: dict[str, Any]) -> bool:
    """Bounded over the whole tested range."""
    return (row["nominal_bounded"] and row["lower_diverged"] is None
            and row["upper_diverged"] is None and row["islands"] == 0)


def _evidence(result: RobustnessResult, example: int, axes: list[str]) -> str:
    """Each paper law's bands on the axes."""
    parts = []
    for law in ("atsmc", "cf-atsmc"):
        archive = f"example{example}-{law}"
        intervals = [f"{axis} {_interval(result.boundary(archive, axis))}" for axis in axes]
        parts.append(f"law {1 if law == 'atsmc' else 2}: " + "; ".join(intervals))
    return " / ".join(parts)


def robustness_claims(result: RobustnessResult, example: int,
                      algorithm: str = "gauss-seidel") -> list:
    """The claims table's rows for Theorem 1, measured on the paper variants (laws 1, 2)
    under one coupling scheme."""

    def holds(axes: list[str]) -> bool:
        return all(_whole(result.boundary(f"example{example}-{law}", axis))
                   for law in ("atsmc", "cf-atsmc") for axis in axes)

    every = [a["name"] for a in result.config["axes"]]
    saturation = ["actuator"]
    parametric = ["plant.m_tip", "disturbance"]
    scheme = f" ({algorithm})"
    return [
        Claim("Theorem 1: all closed-loop signals stay bounded (laws 1 and 2, every axis)" + scheme,
              holds(every), _evidence(result, example, every)),
        Claim("robust to the unknown input saturation (actuator bounds scaled 0.1-1)" + scheme,
              holds(saturation), _evidence(result, example, saturation)),
        Claim("robust to parametric uncertainty (tip payload 0-0.2 kg, disturbance 1-300 x)"
              + scheme, holds(parametric), _evidence(result, example, parametric)),
    ]


def boundaries_table(result: RobustnessResult) -> list[str]:
    """Markdown lines: bounded interval of every archive (rows) on every axis (columns)."""
    axes = [a["name"] for a in result.config["axes"]]
    heads = [a["name"] + (" (log)" if a.get("geometric") else "") for a in result.config["axes"]]
    archives = list(dict.fromkeys(r["archive"] for r in result.boundaries))
    lines = ["| archive | " + " | ".join(heads) + " |", "|---|" + "---|" * len(axes)]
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
