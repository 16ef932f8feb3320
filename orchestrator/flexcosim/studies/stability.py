"""`flexcosim stability`: predicted stability limits of an archive's loop, and measured verdicts.

Builds the linear loop of flexcosim.analysis.stability from the archive's own parameters and the
pure modules of fmus/ (the plant's right-hand side linearised by central differences, the
controller's observer gains from its own code), computes the spectral radius of the one-step
map per scheme, extrapolation order and controller step, bisects rho = 1 for the largest
stable step, and with ``--measure`` runs the same steps through the FMUs (a step-size study's
runs, stored and resumed as a study's) to put the measured verdicts next to the prediction.
docs/cosimulation.md, "Predicted stability".
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.analysis import stability
from flexcosim.files import write_atomically
from flexcosim.models import source_module
from flexcosim.runs.checks import SetupError, check_positive
from flexcosim.runs.progress import ProgressBar
from flexcosim.runs.store import jsonable
from flexcosim.studies.stability_measure import perturbation_growth
from flexcosim.studies.step_size import stability_boundary
from flexcosim.system.model import System

#: Laws whose loop is linear once the plant is linearised (neso_control_laws.LAWS numbers).
LINEAR_LAWS = {4: "linear ADRC", 5: "PID"}
LINEAR_OBSERVER = 1          # neso_observer.LINEAR
SAMPLED, HOLD = 1, 2         # neso_observer discretisations
RK4 = 1                      # the plant's integrator enumeration


@dataclass
class StabilityConfig:
    """What to predict (and measure): the archive, the steps, the schemes and variants."""

    ssp: Path
    steps: list[float]
    algorithms: list[str] = field(default_factory=lambda: list(stability.SCHEMES))
    multiples: list[int] = field(default_factory=lambda: [1])
    extrapolations: list[int] = field(default_factory=lambda: [0])
    extrapolate_at: float = 0.5
    theta_op: float = 0.0
    plant: str = "plant"
    controller: str = "controller"


def _model_values(system: System, name: str, role: str) -> dict[str, Any]:
    component = system.components.get(name)
    if component is None:
        raise SetupError(f"--{role} {name}: the archive has no component of that name "
                         f"(it has {', '.join(system.components)})")
    return dict(component.parameters)


def linear_plant(values: dict[str, Any], theta_op: float) -> stability.LinearPlant:
    """The plant linearised at rest at theta = theta_op, torque 0 (saturation inactive), from
    fmus/plant/flexlink_dynamics.py; refused for the adaptive integrator."""

    dynamics = source_module("plant", "flexlink_dynamics")
    integration = {p.name: values.get(p.name, p.default) for p in dynamics.INTEGRATOR_PARAMETERS}
    if int(integration["integrator"]) != RK4:
        raise SetupError("plant.integrator: the prediction models the RK4 integrator (1); this "
                         f"archive's plant uses {integration['integrator']}")
    model_values = {k: v for k, v in values.items() if k in dynamics.DEFAULT_PARAMETERS}
    model = dynamics.FlexibleLinkModel(model_values)
    x_op = np.zeros(2 + 2 * model.n)
    x_op[0] = theta_op

    def derivatives(x: np.ndarray, tau: float) -> np.ndarray:
        return np.array(model.derivatives_applied(0.0, list(x), tau, 0.0))

    a, b = stability.jacobian(derivatives, x_op, 0.0)
    c = np.zeros(len(x_op))
    c[0] = 1.0
    return stability.LinearPlant(a, b, c, float(integration["max_internal_step"]))


def linear_controller(values: dict[str, Any]) -> tuple[stability.LinearController, int]:
    """The controller FMU's law and observer as a LinearController (laws 4 and 5 with the
    linear observer), from fmus/controller; (controller, law)."""

    laws = source_module("controller", "neso_atsmc_laws")
    observer = source_module("controller", "neso_observer")
    model = laws.NesoAtsmcModel(values)
    p = model.parameters
    law = int(p["law"])
    if law not in LINEAR_LAWS:
        raise SetupError(f"controller.law {law}: the prediction covers the linear laws "
                         f"{', '.join(f'{k} ({v})' for k, v in LINEAR_LAWS.items())}")
    if int(p["observer"]) != LINEAR_OBSERVER:
        raise SetupError(f"controller.observer {int(p['observer'])}: the prediction needs the "
                         "linear observer (1)")
    g0, delta = p["g0"], p["delta"]
    if int(p["obs_discretization"]) == SAMPLED:
        def maps(h: float) -> tuple[np.ndarray, ...]:
            return stability.sampled_observer_maps(g0, observer.sampled_gains(delta, h), h)
    else:
        def maps(h: float) -> tuple[np.ndarray, ...]:
            return stability.held_observer_maps(g0, observer.zoh_transition(1.0 / delta, h))
    measured = int(p["use_measured_torque"]) == 1
    if law == 4:
        wc = p["adrc_wc"]
        ctrl = stability.LinearController(0.0, -np.array([wc * wc, 2.0 * wc, 1.0]) / g0, 0.0,
                                          False, maps, measured)
    else:
        ctrl = stability.LinearController(-p["pid_kp"], np.array([0.0, -p["pid_kd"], 0.0]),
                                          -p["pid_ki"], True, maps, measured)
    return ctrl, law


def _variants(config: StabilityConfig) -> list[tuple[str, int, int]]:
    return [(a, m, k) for a in config.algorithms for m in config.multiples
            for k in config.extrapolations]


#: the most matrix products one one-step map may take, in RK4 substeps of the plant or macro
#: steps of a controller period: about 0.3 s of numpy per map, and a bisection evaluates some
#: fifty maps per variant (larger values only hang: the laws are unstable at a few ms)
MAX_MAP_PRODUCTS = 100_000

#: the largest |--theta-op|: the linearisation's central differences step 1e-6 |theta_op|, so
#: far out they lose the digits of the sin(theta) term (the plant repeats every 2 pi rad)
MAX_THETA_OP = 1000.0


def check_config(config: StabilityConfig, system: System, growth_time: float | None = None,
                 max_steps: float | None = None) -> None:
    """Every option of a prediction (and of ``--measure``'s ``--growth-time``, its runs within
    ``max_steps`` macro steps in all), checked before anything runs or is written: steps and
    multiples within what one map can take, the extrapolation order and point, the operating
    point; a SetupError naming the option."""
    for h in config.steps:
        check_positive(h, "--steps")
    for k in config.extrapolations:
        if k not in (0, 1, 2):
            raise SetupError(f"--extrapolation {k}: choose 0, 1 or 2")
    for m in config.multiples:
        if not 1 <= m <= MAX_MAP_PRODUCTS:
            raise SetupError(f"--controller-multiples {m}: must be an integer from 1 to "
                             f"{MAX_MAP_PRODUCTS} (one period is M plant steps, each a matrix "
                             "product of the prediction)")
    if not (math.isfinite(config.extrapolate_at) and 0.0 <= config.extrapolate_at <= 1.0):
        raise SetupError(f"--extrapolate-at {config.extrapolate_at:g}: must be a number from 0 "
                         "to 1 (where in the period it is held over the torque is evaluated)")
    if not (math.isfinite(config.theta_op) and abs(config.theta_op) <= MAX_THETA_OP):
        raise SetupError(f"--theta-op {config.theta_op:g}: must be a finite angle within "
                         f"+-{MAX_THETA_OP:g} rad (the linearisation's difference step grows "
                         "with it; the plant repeats every 2 pi rad)")
    _check_substeps(config, _model_values(system, config.plant, "plant"))
    check_positive(growth_time, "--growth-time")
    if growth_time is not None and max_steps is not None:
        total = 2 * len(config.algorithms) * sum(growth_time / h for h in set(config.steps))
        if total > max_steps:
            raise SetupError(f"--growth-time {growth_time:g}: the perturbation runs make "
                             f"{total:.4g} macro steps in all, more than the limit "
                             f"{max_steps:.4g}: shorten it or raise the limit with --max-steps")


def _check_substeps(config: StabilityConfig, values: dict[str, Any]) -> None:
    """The largest step in RK4 substeps of the plant's max_internal_step, within the limit."""
    dynamics = source_module("plant", "flexlink_dynamics")
    integration = {p.name: values.get(p.name, p.default) for p in dynamics.INTEGRATOR_PARAMETERS}
    internal = float(integration["max_internal_step"])
    largest = max(config.steps)
    substeps = math.ceil(largest / internal - 1e-12)
    if substeps > MAX_MAP_PRODUCTS:
        raise SetupError(f"--steps {largest:g}: {float(substeps):.3g} RK4 substeps of the "
                         f"plant's max_internal_step {internal:g} s in one step's map, more than "
                         f"{MAX_MAP_PRODUCTS}: give steps up to {MAX_MAP_PRODUCTS * internal:g} s "
                         "(the laws are unstable at a few ms)")


def predict(config: StabilityConfig, system: System) -> dict[str, Any]:
    """Spectral radius per variant and step, and each variant's predicted largest stable step
    (bisection on rho = 1 after the first given step where rho >= 1)."""
    check_config(config, system)
    plant = linear_plant(_model_values(system, config.plant, "plant"), config.theta_op)
    ctrl, law = linear_controller(_model_values(system, config.controller, "controller"))
    steps = sorted(set(config.steps))
    variants = []
    for algorithm, multiple, order in _variants(config):
        def radius(h: float, a=algorithm, m=multiple, k=order) -> float:
            return stability.spectral_radius(stability.step_map(
                plant, ctrl, h, a, m, k, config.extrapolate_at))
        try:
            limit = stability.largest_stable_step(radius, steps)
        except ValueError:
            limit, note = None, f"none: unstable already at {steps[0]:g} s"
        else:
            note = "" if limit is not None else f"beyond {steps[-1]:g} s (stable at every step)"
        variants.append({"algorithm": algorithm, "controller_multiple": multiple,
                         "extrapolation": order, "radius": [radius(h) for h in steps],
                         "predicted_largest_stable_step": limit, "note": note})
    return {"law": law, "law_name": LINEAR_LAWS[law], "theta_op": config.theta_op,
            "extrapolate_at": config.extrapolate_at, "steps": steps, "variants": variants,
            "plant_states": len(plant.A)}


def _bracket(verdicts: list[tuple[float, bool]]) -> list[float | None]:
    """[largest step with every smaller one good, smallest step that is not]."""

    boundary = stability_boundary([h for h, _ in verdicts], [ok for _, ok in verdicts])
    return [boundary["largest_bounded_step"], boundary["smallest_unbounded_step"]]


def _zero_order_hold_variant(prediction: dict[str, Any], algorithm: str) -> dict[str, Any] | None:
    """The variant measured runs compare with: the scheme at the base rate, no extrapolation."""
    for variant in prediction["variants"]:
        if (variant["algorithm"], variant["controller_multiple"], variant["extrapolation"]) \
                == (algorithm, 1, 0):
            return variant
    return None


def attach_bounded(prediction: dict[str, Any], runs: list[dict[str, Any]]) -> None:
    """The study's verdicts (bounded over the run, flexcosim.studies.step_size) and their bracket."""
    for algorithm in {r["algorithm"] for r in runs}:
        variant = _zero_order_hold_variant(prediction, algorithm)
        mine = sorted((r["step"], bool(r["bounded"])) for r in runs
                      if r["algorithm"] == algorithm and r.get("group") is None)
        if variant is not None and mine:
            variant["bounded"] = [{"step": h, "bounded": ok} for h, ok in mine]
            variant["bounded_bracket"] = _bracket(mine)


def attach_growth(prediction: dict[str, Any], growth: list[dict[str, Any]]) -> None:
    """The perturbation verdicts (flexcosim.studies.stability_measure) and their bracket."""
    for algorithm in {g["algorithm"] for g in growth}:
        variant = _zero_order_hold_variant(prediction, algorithm)
        mine = sorted((g for g in growth if g["algorithm"] == algorithm), key=lambda g: g["step"])
        if variant is not None and mine:
            variant["measured"] = mine
            variant["measured_bracket"] = _bracket([(g["step"], g["stable"]) for g in mine])


def write_tables(prediction: dict[str, Any], out: Path) -> list[Path]:
    """stability.json (everything) and stability.csv (one row per variant and step)."""

    out.mkdir(parents=True, exist_ok=True)
    json_path, csv_path = out / "stability.json", out / "stability.csv"
    write_atomically(json_path, json.dumps(jsonable(prediction), indent=1).encode())
    lines: list[list[Any]] = [["algorithm", "controller_multiple", "extrapolation", "step",
                               "spectral_radius", "predicted_stable", "measured_stable",
                               "measured_growth_per_step", "bounded"]]
    for v in prediction["variants"]:
        measured = {m["step"]: m for m in v.get("measured", [])}
        bounded = {m["step"]: m["bounded"] for m in v.get("bounded", [])}
        for h, rho in zip(prediction["steps"], v["radius"]):
            m = measured.get(h, {})
            growth = m.get("measured_growth_per_step")
            lines.append([v["algorithm"], v["controller_multiple"], v["extrapolation"], h,
                          f"{rho:.9g}", rho < 1.0, m.get("stable", ""),
                          "" if growth is None else f"{growth:.9g}", bounded.get(h, "")])
    from io import StringIO

    text = StringIO()
    csv.writer(text, lineterminator="\n").writerows(lines)
    write_atomically(csv_path, text.getvalue().encode())
    return [json_path, csv_path]


def summary_lines(prediction: dict[str, Any]) -> list[str]:
    """One line per variant: predicted largest stable step, and the measured bracket."""
    lines = [f"law {prediction['law']} ({prediction['law_name']}), plant linearised at theta = "
             f"{prediction['theta_op']:g} rad, saturation inactive"]
    for v in prediction["variants"]:
        limit = v["predicted_largest_stable_step"]
        text = f"{limit * 1e3:.4g} ms" if limit is not None else v["note"]
        what = f"{v['algorithm']}, controller every {v['controller_multiple']} step(s), " \
               f"extrapolation {v['extrapolation']}"
        line = f"{what}: predicted largest stable step {text}"
        for key, what in (("measured_bracket", "a perturbation decays"),
                          ("bounded_bracket", "bounded")):
            if key in v:
                low, high = (f"{h * 1e3:.4g} ms" if h is not None else "none" for h in v[key])
                line += f"; measured {what} up to {low}, not at {high}"
        lines.append(line)
    return lines


def radius_figure(prediction: dict[str, Any], out: Path) -> list[Path]:
    """stability.png: spectral radius against step per variant, rho = 1, the predicted limits
    (dotted) and the measured verdicts on the curve of their scheme."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    steps = np.array(prediction["steps"])
    for v in prediction["variants"]:
        label = f"{v['algorithm']}, m={v['controller_multiple']}, k={v['extrapolation']}"
        (line,) = ax.semilogx(steps * 1e3, v["radius"], label=label)
        rho_at = dict(zip(prediction["steps"], v["radius"]))
        for m in v.get("measured", []):
            marker = "o" if m["stable"] else "x"
            ax.plot(m["step"] * 1e3, rho_at.get(m["step"], 1.0), marker, color=line.get_color(),
                    markersize=7)
        if v["predicted_largest_stable_step"] is not None:
            ax.axvline(v["predicted_largest_stable_step"] * 1e3, color=line.get_color(),
                       linestyle=":", linewidth=0.8)
    ax.axhline(1.0, color="black", linewidth=0.8)
    ax.set_xlabel("macro step h [ms]")
    ax.set_ylabel("spectral radius of the one-step map")
    ax.set_title(f"law {prediction['law']} ({prediction['law_name']}): predicted stability "
                 "(measured through the FMUs: o a perturbation decays, x it does not)", fontsize=9)
    top = max(1.05, min(2.0, max(max(v["radius"]) for v in prediction["variants"])))
    ax.set_ylim(min(0.95, min(min(v["radius"]) for v in prediction["variants"])), top)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    path = out / "stability.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def check_replaced_roles(replace: dict[str, Any], plant: str, controller: str) -> None:
    """The prediction models the archive's own plant and controller (their pure modules and
    parameters): replacing either is refused in one line; other components may be replaced
    (docs/cosimulation.md#bring-your-own-controller)."""
    for name in (plant, controller):
        if name in replace:
            raise SetupError(f"--replace {name}={replace[name]}: the prediction linearises the "
                             f"archive's own {name} (its model and parameters); measure a "
                             "replaced one with `flexcosim study`")


def measure_growth(config: StabilityConfig, stop_time: float,
                   replace: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """The perturbation verdict of every scheme and step (flexcosim.studies.stability_measure),
    with the zero-order hold at the base rate: what the master runs today; ``replace``: the
    components replaced in every run."""

    check_positive(stop_time, "--growth-time")
    pairs = [(a, h) for a in config.algorithms for h in sorted(set(config.steps))]
    bar = ProgressBar("perturbation runs")
    verdicts = []
    for i, (algorithm, h) in enumerate(pairs):
        verdicts.append(perturbation_growth(config.ssp, algorithm, h, stop_time, config.plant,
                                            config.controller, replace=replace))
        bar((i + 1) / len(pairs))
    bar.close()
    return verdicts
