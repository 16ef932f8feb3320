"""The points of a robustness map's axes checked against the FMUs before anything runs.

A map bisects real values between its grid points, so every value it may run must be one
the FMU accepts: otherwise the FMU refuses the point at initialisation, the map counts it as
diverged and reports a boundary that is only the edge of what can be set. Refused here, in
one line naming the option, the value and what is allowed:

- an axis over an Enumeration or Boolean variable, a non-integer end of an axis over an
  Integer one (whose grid and bisection run integers only), a scale over an Integer;
- a point where the parameters break a rule between several of them (``tau_min <
  tau_max``, ...): the rules are the models' own declarations (fmus/common/
  flexcosim_parameters.py, read from the FMU sources, as the native build reads them);
- a macro step longer than the run.

See docs/robustness.md#maps.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import Any

from flexcosim.models import DECLARATIONS, source_module
from flexcosim.runs.setup import SetupError
from flexcosim.system.model import System
from flexcosim.system.settings import SettingError, settable_variable


@functools.cache
def model_declarations(model: str) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """(parameter declarations, cross-parameter rules) of a flexcosim model; empty for a
    model this project does not declare (its FMU checks its own parameters)."""

    if model not in DECLARATIONS:
        return (), ()
    folder, name, parameter_tuples, rule_tuples = DECLARATIONS[model]
    module = source_module(folder, name)
    return (tuple(p for t in parameter_tuples for p in getattr(module, t)),
            tuple(r for t in rule_tuples for r in getattr(module, t)))


@functools.cache
def _model_name(fmu: str) -> str:
    from fmpy import read_model_description

    return read_model_description(fmu).modelName


def cross_rule_problem(system: System, component: str, values: dict[str, float]) -> str | None:
    """The first rule between parameters of ``component`` that ``values`` (name -> value,
    over the system's bindings and the declared defaults) break, as a sentence; else None."""
    parameters, rules = model_declarations(_model_name(str(system.components[component].fmu)))
    if not rules:
        return None
    bound = system.components[component].parameters
    numbers = {}
    for parameter in parameters:
        value = values.get(parameter.name, bound.get(parameter.name, parameter.default))
        try:
            numbers[parameter.name] = float(value)
        except (TypeError, ValueError):
            continue  # an individual problem, reported by the range check
    for rule in rules:
        problem = rule.problem(numbers)
        if problem:
            return problem.removeprefix("parameter ")
    return None


def integer_references(system: System, references: Iterable[str], option: str) -> list[str]:
    """The references of an axis that are Integer in the FMU (a map runs integers only on
    them); refuse one that is neither Real nor Integer: a map orders and bisects numbers."""

    integers = []
    for reference in references:
        try:
            variable = settable_variable(system, reference, option)
        except SettingError as error:
            raise SetupError(str(error)) from None
        if variable.type == "Integer":
            integers.append(reference)
        elif variable.type != "Real":
            raise SetupError(f"{option}: {reference} is {variable.type} in the FMU, and a map "
                             "orders and bisects numbers, so its axes are Real or Integer "
                             f"parameters (map it point by point with flexcosim sweep --vary "
                             f"{reference}=V1,V2,...)")
    return integers


def check_settings_rules(system: System, values: dict[str, Any], option: str = "--set") -> None:
    """Refuse ``--set`` values of a study or sweep that break a rule between parameters (the
    FMU would refuse every run at initialisation, and the batch would have no result)."""
    numbers = {}
    for reference, value in values.items():
        try:
            numbers[reference] = float(value)
        except (TypeError, ValueError):
            continue  # not a number: not in a rule
    check_cross_rules(system, option, [("the values set", numbers)],
                      advice="the FMU refuses every run with them")


def check_cross_rules(system: System, option: str,
                      points: Iterable[tuple[str, dict[str, float]]],
                      advice: str = "the FMU refuses such points, keep the axis inside the rule"
                      ) -> None:
    """Refuse the first point (where it lies on the axis, {reference: value}) that breaks a
    rule between parameters."""
    for where, point in points:
        by_component: dict[str, dict[str, float]] = {}
        for reference, value in point.items():
            component, _, variable = reference.partition(".")
            by_component.setdefault(component, {})[variable] = value
        for component, values in by_component.items():
            problem = cross_rule_problem(system, component, values)
            if problem:
                values = ", ".join(f"{r} = {v:g}" for r, v in point.items())
                raise SetupError(f"{option}: at {where} ({values}) {problem}; {advice}")


def check_steps(steps: Iterable[float], duration: float) -> None:
    """Refuse macro steps longer than the run (it would end before its first step ends)."""
    longer = sorted(h for h in steps if h > duration)
    if longer:
        raise SetupError(f"--steps {' '.join(f'{h:g}' for h in longer)}: longer than the run "
                         f"({duration:g} s); give steps <= {duration:g} s")
