"""The paper's examples (section IV): runs, metrics and figures of ``flexcosim paper``.

``run_example`` runs one example for the laws the paper compares (1 ATSMC, 2 chattering-free
ATSMC, 3 the adaptive super-twisting TSMC of its ref. [1], reconstructed) plus the linear
ADRC baseline, from the archives ``flexcosim build`` writes, and returns the recorded data
and the measures of docs/controller.md. ``write_outputs`` renders them: the
paper's figures (hub angle, tracking error, control signals with the saturation bounds,
sliding variables, observer error), a tip-deflection figure the paper lacks, metrics.md and
metrics.csv, and one CSV per law.

The runs use the Gauss-Seidel exchange at a 1 ms step (the exact zero-order-hold sampled-data
loop: the controller's u at t_k is computed from y(t_k)); see flexcosim.master.execution.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexcosim.analysis.metrics import METRIC_UNITS, ControlMetrics, control_metrics
from flexcosim.figures import plots
from flexcosim.master.execution import Master
from flexcosim.master.result_files import write_csv
from flexcosim.packaging.fmus import law_suffixes, ssp_name
from flexcosim.packaging.native import native_archive
from flexcosim.paper.sensing import profile_parameters, sensed_archive
from flexcosim.system.ssp import read_system

#: The laws of ``flexcosim paper``: the paper's three and the ADRC baseline.
PAPER_LAWS = (1, 2, 3, 4)

LAW_NAMES = {
    1: "ATSMC (eq. 17)",
    2: "chattering-free ATSMC (eq. 28)",
    3: "adaptive super-twisting TSMC (ref. [1], reconstructed)",
    4: "linear ADRC (baseline)",
    5: "PID (baseline)",
}

#: The paper's figure numbers for each example.
FIGURES = {
    1: {"angle": 3, "error": 4, "control": 5, "sliding": 6, "observer": 7},
    2: {"angle": 8, "error": 9, "control": 10, "sliding": 12, "observer": 11},
}

RECORDED = [
    "reference.r", "plant.theta", "plant.dtheta", "plant.tip_deflection", "plant.tip_angle",
    "plant.tau_applied", "plant.Omega", "controller.u", "controller.e", "controller.s",
    "controller.x2_hat", "controller.Omega_hat", "controller.theta_hat",
]


@dataclass
class LawRun:
    """One law's run of an example."""

    law: int
    name: str
    data: np.ndarray
    metrics: ControlMetrics
    error: str | None


@dataclass
class ExampleResult:
    """Every law's run of one example, with the scenario's saturation bounds."""

    example: int
    runs: list[LawRun]
    tau_min: float
    tau_max: float
    step_size: float
    stop_time: float


def run_example(example: int, build: Path, laws: tuple[int, ...] = PAPER_LAWS,
                step_size: float | None = None, stop_time: float | None = None,
                algorithm: str = "gauss-seidel", transient: float = 5.0,
                progress=None, native: bool = False, sensing: str | None = None,
                rig: bool = False) -> ExampleResult:
    """Run example ``example`` (1 or 2) for each law; ``transient``: RMS window start [s];
    ``native``: on the native twins of the archives (flexcosim.packaging.native);
    ``sensing``: a profile of flexcosim.paper.sensing, run on the archives with the sensor
    (with ``rig``: on the laboratory rig's, docs/controller.md#gains-for-the-rig)."""
    if example not in FIGURES:
        raise ValueError(f"example {example} does not exist: the paper has examples 1 and 2")
    sensor = profile_parameters(sensing) if sensing is not None else None
    runs = []
    tau_min = tau_max = math.nan
    h = t_stop = math.nan
    for index, law in enumerate(laws):
        archive = build / "ssp" / ssp_name(example, law)
        if sensor is not None or rig:
            archive = sensed_archive(build, example, law_suffixes()[law], rig)
        if not archive.exists():
            raise FileNotFoundError(f"{archive}: run `flexcosim build` first")
        if native:
            archive = native_archive(archive)
        system = read_system(archive)
        if sensor is not None:
            system.components["sensor"].parameters.update(sensor)
        plant = system.components["plant"].parameters
        tau_min, tau_max = float(plant["tau_min"]), float(plant["tau_max"])
        master = Master(system, step_size=step_size, algorithm=algorithm, record=RECORDED)

        def report(fraction: float, index: int = index) -> None:
            if progress is not None:
                progress((index + fraction) / len(laws))

        result = master.run(stop_time=stop_time, progress=report)
        h, t_stop = result.step_size, result.stop_time
        # with a sensor the controller's e is its measurement's: the true error is theta - r
        metrics = control_metrics(result.data, transient=transient, tau_min=tau_min,
                                  tau_max=tau_max, measured_error="sensor" not in system.components)
        runs.append(LawRun(law, LAW_NAMES[law], result.data, metrics,
                           str(result.error) if result.error else None))
    return ExampleResult(example, runs, tau_min, tau_max, h, t_stop)


@dataclass
class Claim:
    """One of the paper's comparative claims, measured on our plant."""

    claim: str
    holds: bool
    evidence: str


def check_claims(result: ExampleResult) -> list[Claim]:
    """The paper's section IV claims, measured: what holds and what does not.

    Faster tracking: the settling time to the 0.02 rad band (and ITAE). Control amplitude:
    max |u| over the whole run. Chattering: the total variation of u per second. Laws 1, 2 and
    3 must all be in ``result``.
    """
    m = {run.law: run.metrics for run in result.runs}
    if not {1, 2, 3} <= set(m):
        raise ValueError("the claims compare laws 1, 2 and 3")
    claims = [
        Claim("ATSMC (law 1) tracks faster than the method of ref. [1] (law 3)",
              m[1].settling_time < m[3].settling_time,
              f"settling to 0.02 rad: {m[1].settling_time:.3g} s vs {m[3].settling_time:.3g} s; "
              f"ITAE {m[1].itae:.3g} vs {m[3].itae:.3g} rad.s2"),
        Claim("the chattering-free law (law 2) has the smallest control amplitude",
              m[2].max_abs_u < min(m[1].max_abs_u, m[3].max_abs_u),
              f"max abs(u): law 2 {m[2].max_abs_u:.3g}, law 1 {m[1].max_abs_u:.3g}, "
              f"law 3 {m[3].max_abs_u:.3g} N.m"),
        Claim("ATSMC (law 1) chatters less than the method of ref. [1] (law 3)",
              m[1].total_variation_rate < m[3].total_variation_rate,
              f"total variation of u: {m[1].total_variation_rate:.4g} vs "
              f"{m[3].total_variation_rate:.4g} N.m/s"),
        Claim("the chattering-free law (law 2) chatters less than the method of ref. [1] (law 3)",
              m[2].total_variation_rate < m[3].total_variation_rate,
              f"total variation of u: {m[2].total_variation_rate:.4g} vs "
              f"{m[3].total_variation_rate:.4g} N.m/s"),
    ]
    return claims


@dataclass
class RobustnessRows:
    """What ``flexcosim paper --robustness`` adds to the claims table (flexcosim.paper.robustness):
    Theorem 1's claims measured on the maps, and the bounded interval of every law (by its
    archive suffix) on every axis."""

    claims: list[Claim]
    axes: list[str]
    intervals: dict[str, dict[str, str]]


def metrics_table(result: ExampleResult, robustness: RobustnessRows | None = None
                  ) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the metrics table (one row per law); with ``robustness``, a column
    per map axis: the law's bounded interval around the nominal point."""
    fields = list(METRIC_UNITS)
    axes = robustness.axes if robustness else []
    header = ["law", "name"] + [f"{f} [{METRIC_UNITS[f]}]" for f in fields]
    header += [f"bounded {axis}" for axis in axes]
    rows = []
    for run in result.runs:
        values = run.metrics.as_dict()
        intervals = robustness.intervals.get(law_suffixes()[run.law], {}) if robustness else {}
        rows.append([str(run.law), run.name] + [f"{values[f]:.4g}" for f in fields]
                    + [intervals.get(axis, "not mapped") for axis in axes])
    return header, rows


def write_outputs(result: ExampleResult, out: Path) -> list[Path]:
    """Figures, metrics.md/metrics.csv and per-law CSVs of one example into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for run in result.runs:
        written.append(write_csv(run.data, out / f"example{result.example}-"
                                 f"{law_suffixes()[run.law]}.csv"))
    written += plots.paper_figures(result, FIGURES[result.example], out)
    return written + write_metrics(result, out)


def write_metrics(result: ExampleResult, out: Path, robustness: RobustnessRows | None = None
                  ) -> list[Path]:
    """metrics.csv and metrics.md (the measures and the claims table); ``robustness`` adds the
    maps' claims rows and each law's bounded intervals (docs/robustness.md)."""
    header, rows = metrics_table(result, robustness)
    csv_path = out / "metrics.csv"
    with open(csv_path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)
    md_path = out / "metrics.md"
    lines = [f"# Example {result.example}: control measures",
             "",
             f"Step {result.step_size:g} s (Gauss-Seidel), {result.stop_time:g} s; RMS, max and "
             f"observer measures over t >= 5 s; saturation [{result.tau_min:g}, "
             f"{result.tau_max:g}] N.m. Measures: docs/controller.md."
             + (" Bounded intervals: the robustness maps (robustness/robustness.md)."
                if robustness else ""),
             "",
             "| " + " | ".join(header) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    claims = check_claims(result) if {1, 2, 3} <= {run.law for run in result.runs} else []
    claims += robustness.claims if robustness else []
    if claims:
        lines += ["", "## The paper's claims, measured on this plant", "",
                  "| claim | holds here | evidence |", "|---|---|---|"]
        lines += [f"| {c.claim} | {'yes' if c.holds else 'no'} | {c.evidence} |" for c in claims]
    failures = [f"- law {run.law}: {run.error}" for run in result.runs if run.error]
    if failures:
        lines += ["", "Runs that ended early:", *failures]
    md_path.write_text("\n".join(lines) + "\n")
    return [csv_path, md_path]
