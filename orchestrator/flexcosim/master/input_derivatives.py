"""FMI 2.0 input derivatives: the master passes the time derivatives of the exchanged values
to the inputs of FMUs that declare ``canInterpolateInputs``, so that they integrate each
input as a polynomial in time across the step instead of holding it.

At each set of an instance's inputs, the derivatives of each connected input come from its
source: ``fmi2GetRealOutputDerivatives`` (orders 1 up to ``maxOutputDerivativeOrder``, at
most 2) when the source declares ``maxOutputDerivativeOrder >= 1`` and answers for that output
(asked once at the first exchange; an output it refuses falls back), else the first
derivative of the line through the input's last two exchanged values (a backward difference
over the past step: the same information as ``--extrapolation 1``). The values themselves
are the exchanged ones, unchanged; the derivatives are set with ``fmi2SetRealInputDerivatives``
right after ``fmi2SetReal``. Instances that do not declare ``canInterpolateInputs`` get their
values only; a system in which none does is refused with one line (pythonfmu 0.7.0's FMUs
answer both calls with fmi2Error). docs/cosimulation.md#input-derivatives.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any

from flexcosim.master.fmu_instance import FmuInstance
from flexcosim.master.python_component import IN_PROCESS
from flexcosim.system.model import SystemDefinitionError

#: the highest derivative order the master passes (the native FMUs take 1 and 2)
MAX_ORDER = 2


def can_interpolate(instance: FmuInstance) -> bool:
    """Whether the instance's FMU declares canInterpolateInputs."""
    co_simulation = instance.md.coSimulation
    return bool(co_simulation is not None and getattr(co_simulation, "canInterpolateInputs", False))


def output_order(instance: FmuInstance) -> int:
    """The output derivative order the master asks of the instance (0: none)."""
    co_simulation = instance.md.coSimulation
    declared = int(co_simulation.maxOutputDerivativeOrder or 0) if co_simulation else 0
    return min(declared, MAX_ORDER)


def check_takers(instances: list[FmuInstance]) -> None:
    """One line if an instance is an FMI 3.0 FMU (these are FMI 2.0 calls) or if no instance
    with inputs declares canInterpolateInputs (an in-process component takes none: its inputs
    are held, flexcosim.master.python_component)."""
    check_described_takers({i.name: (i.calls.version, i.n_inputs > 0, can_interpolate(i))
                            for i in instances})


def check_descriptions(descriptions: dict[str, Any]) -> None:
    """:func:`check_takers` on the components' model descriptions (FMPy's or the master's,
    by component name), before any FMU is loaded: what a study checks while planning."""
    check_described_takers({name: (md.fmiVersion,
                                   any(v.causality == "input" for v in md.modelVariables),
                                   bool(getattr(md.coSimulation, "canInterpolateInputs", False)))
                            for name, md in descriptions.items()})


def check_described_takers(components: dict[str, tuple[str, bool, bool]]) -> None:
    """The rule of both checks, on (FMI version, has inputs, declares canInterpolateInputs)
    per component name."""
    fmi3 = [name for name, (version, _, _) in components.items() if version not in ("2.0", IN_PROCESS)]
    if fmi3:
        raise SystemDefinitionError(
            f"--input-derivatives: {', '.join(fmi3)} {'is' if len(fmi3) == 1 else 'are'} FMI 3.0; "
            "the master passes input derivatives to FMI 2.0 FMUs only (fmi2SetRealInputDerivatives)")
    if not any(inputs and takes for _, inputs, takes in components.values()):
        names = ", ".join(name for name, (_, inputs, _) in components.items() if inputs) or "none"
        raise SystemDefinitionError(
            f"--input-derivatives: no component with inputs declares canInterpolateInputs "
            f"(components with inputs: {names}); the pythonfmu FMUs do not (their binary "
            "answers fmi2Error): use the native build")


class _Source:
    """Where one input's derivatives come from: its source's output, asked through
    fmi2GetRealOutputDerivatives (``order`` > 0), or the backward difference (order 0)."""

    def __init__(self, instance: FmuInstance, out_index: int) -> None:
        self.instance = instance
        self.order = output_order(instance)
        vr = instance.output_refs[out_index]
        self.refs = (ctypes.c_uint * max(1, self.order))(*[vr] * self.order)
        self.orders = (ctypes.c_int * max(1, self.order))(*range(1, self.order + 1))
        self.values = (ctypes.c_double * max(1, self.order))()
        self.probed = False
        if self.order:
            self.call = instance.raw_function("fmi2GetRealOutputDerivatives")

    def read(self) -> bool:
        """The source's derivatives into ``values``; False (and order 0 from now) if the
        source refuses them at the first ask, an error after that."""
        if not self.order:
            return False
        status = self.call(self.instance.handle, self.refs,
                           ctypes.c_size_t(self.order), self.orders, self.values)
        if status and not self.probed:
            self.order = 0
            return False
        self.probed = True
        if status:
            self.instance.check("fmi2GetRealOutputDerivatives", status, self.instance.time)
        return True


class InputDerivatives:
    """The input derivatives of one instance: ``wrap(set_call)`` gives a set call that sets
    the values, then their derivatives of order 1 (and 2 where the source gives them)."""

    def __init__(self, instance: FmuInstance, sources: list[_Source | None]) -> None:
        self.instance = instance
        self.sources = sources
        n = instance.n_inputs
        self.refs = (ctypes.c_uint * (MAX_ORDER * n))(*list(instance.input_refs) * MAX_ORDER)
        self.orders = (ctypes.c_int * (MAX_ORDER * n))(*[k for k in (1, 2) for _ in range(n)])
        self.values = (ctypes.c_double * (MAX_ORDER * n))()
        self.history: list[tuple[float, list[float]]] = []  # the last two points
        self.call = instance.raw_function("fmi2SetRealInputDerivatives")

    def derivatives(self) -> None:
        """Fill ``values`` (order 1 for every input, then order 2) at the instance's time."""
        n, time = self.instance.n_inputs, self.instance.time
        current = list(self.instance.input_values)
        if self.history and self.history[-1][0] == time:  # a second set at the same point
            self.history.pop()
        self.history = [*self.history[-1:], (time, current)]
        for i, source in enumerate(self.sources):
            first = second = 0.0
            if source is not None and source.read():
                first = source.values[0]
                second = source.values[1] if source.order > 1 else 0.0
            elif len(self.history) == 2:
                (t_prev, previous), _ = self.history
                first = (current[i] - previous[i]) / (time - t_prev)
            self.values[i], self.values[n + i] = first, second

    def wrap(self, set_call: Callable[[], int]) -> Callable[[], int]:
        """The set call followed by fmi2SetRealInputDerivatives (the first failing status)."""
        instance = self.instance
        size = ctypes.c_size_t(MAX_ORDER * instance.n_inputs)

        def call() -> int:
            status = set_call()
            if status:
                return status
            self.derivatives()
            status = self.call(instance.handle, self.refs, size, self.orders,
                               self.values)
            if status:
                instance.check("fmi2SetRealInputDerivatives", status, instance.time)
            return 0

        return call


def input_derivatives(instances: list[FmuInstance], transfers) -> dict[int, InputDerivatives]:
    """Per instance (by id) that declares canInterpolateInputs and has inputs, its input
    derivatives, with each input's source from the wiring's transfers."""
    check_takers(instances)
    source_of: dict[tuple[int, int], _Source] = {}
    for instance, targets in zip(instances, transfers):
        for out_index, target, in_index in targets:
            source_of[(id(target), in_index)] = _Source(instance, out_index)
    result = {}
    for instance in instances:
        if instance.n_inputs and can_interpolate(instance):
            sources = [source_of.get((id(instance), i)) for i in range(instance.n_inputs)]
            result[id(instance)] = InputDerivatives(instance, sources)
    return result
