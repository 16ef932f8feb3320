"""The knowns each plant output and state derivative depends on, traced through its equations.

The Model Exchange plant must list, for every Output and Derivative, the inputs and
continuous states it depends on (FMI 2.0, ModelStructure: a listed set is complete); its FMI
3.0 build also the independent variable time. Rather than typing these per variable, the
build runs the plant's one ``outputs_and_derivatives`` (fmus/plant/flexlink_dynamics.py)
once on ``Traced`` numbers, each carrying the set of knowns it was computed from, so that the
sets follow the equations (docs/hosting.md, "Model Exchange").

The trace is structural: a product with a parameter that happens to be 0 keeps the
dependency, so the sets hold for every parameter value. It runs with the largest n_modes and
a tip mass (the branch that couples the modes), and with the unsaturated branch of sat(tau)
(the one that depends on tau): a superset of every other branch. A comparison of a traced
number raises, so a new branch on a known fails the build instead of hiding a dependency.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

from flexcosim.models import source_module

#: The name the trace gives the independent variable.
TIME = "time"


class Traced:
    """A number known only by the set of knowns it depends on."""

    __slots__ = ("knowns",)

    def __init__(self, knowns: frozenset[str] = frozenset()) -> None:
        self.knowns = knowns

    def _with(self, other: object) -> Traced:
        return Traced(self.knowns | knowns_of(other))

    __add__ = __radd__ = __sub__ = __rsub__ = _with
    __mul__ = __rmul__ = __truediv__ = __rtruediv__ = __pow__ = __rpow__ = _with

    def __neg__(self) -> Traced:
        return self

    def _refuse(self, other: object) -> bool:
        raise TypeError("a branch on a traced known: the trace cannot follow both ways")

    __lt__ = __le__ = __gt__ = __ge__ = __eq__ = __ne__ = _refuse
    __hash__ = None


def knowns_of(value: object) -> frozenset[str]:
    """The knowns ``value`` depends on (none for a plain number)."""
    return value.knowns if isinstance(value, Traced) else frozenset()


def _function(name: str):
    real = getattr(math, name)
    return lambda x: Traced(x.knowns) if isinstance(x, Traced) else real(x)


#: ``math`` for the traced module: sin and cos of a traced number keep its knowns.
_TRACED_MATH = SimpleNamespace(**{**{name: getattr(math, name) for name in dir(math)
                                     if not name.startswith("_")},
                                  "sin": _function("sin"), "cos": _function("cos")})


def _unsaturated(model_class: type) -> type:
    """``model_class`` on the unsaturated branch of sat(tau), the one that depends on tau."""

    class Unsaturated(model_class):
        __slots__ = ()

        def saturate(self, tau: object) -> object:
            return tau

    return Unsaturated


def plant_dependencies(state_names: list[str]) -> tuple[dict[str, frozenset[str]],
                                                        list[frozenset[str]]]:
    """({output: its knowns}, [the knowns of each state's derivative]) of the plant whose ME
    state vector is ``state_names`` (theta, dtheta, the modal coordinates, their rates); the
    knowns are named by state, input (tau, tau_ext) and ``TIME``."""
    dyn = source_module("plant", "flexlink_dynamics")
    n_modes = int(next(p for p in dyn.PARAMETERS if p.name == "n_modes").maximum)
    model = _unsaturated(dyn.FlexibleLinkModel)({**dyn.DEFAULT_PARAMETERS, "n_modes": n_modes,
                                                  "m_tip": 1.0})
    if 2 + 2 * model.n != len(state_names):
        raise ValueError(f"the plant has {2 + 2 * model.n} states, not {len(state_names)}")
    x = [Traced(frozenset({name})) for name in state_names]
    real_math, dyn.math = dyn.math, _TRACED_MATH
    try:  # the module may be one a loaded plant FMU also runs on: its math is put back
        values, derivative = model.outputs_and_derivatives(
            Traced(frozenset({TIME})), x, Traced(frozenset({"tau"})), Traced(frozenset({"tau_ext"})))
    finally:
        dyn.math = real_math
    outputs = {name: knowns_of(value) for name, value in zip(dyn.OUTPUT_NAMES, values)}
    return outputs, [knowns_of(value) for value in derivative]
