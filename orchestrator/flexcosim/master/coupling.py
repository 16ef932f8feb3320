"""The order of value exchange at a communication point, from variable-level dependencies.

Pure planning (no FMI): given which outputs are connected to which inputs and which inputs
each output depends on directly (ModelStructure/Outputs), produce the sequence of reads
(fmi2GetReal) and writes (fmi2SetReal) that makes every exchanged value consistent with the
inputs of the same instant: the Gauss-Seidel exchange.

Dependencies are followed per variable, not per component: the plant's ``theta`` does not
depend on its torque input while its ``tau_applied`` does, so a loop plant -> controller ->
plant through ``theta -> y``, ``u -> tau`` and ``tau_applied -> controller.tau_applied`` is not
an algebraic loop (the controller's outputs do not depend on its ``tau_applied`` input) and
the plan reads the plant twice: ``theta`` first, ``tau_applied`` after the new torque is set.
A true cycle of direct dependencies is an algebraic loop and is refused. The registries of the
coupling schemes (``ALGORITHMS``) and stepping loops (``CORES``) are here too;
docs/cosimulation.md describes them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

Port = tuple[str, str]  # (component, variable)


class AlgebraicLoopError(ValueError):
    """A cycle of direct feedthrough: no exchange order exists."""


@dataclass
class Action:
    """Read ``outputs`` of ``component`` ("get") or write all its inputs ("set")."""

    kind: str
    component: str
    outputs: list[str] = field(default_factory=list)


def plan_exchange(components: Sequence[str],
                  connections: Iterable[tuple[str, str, str, str]],
                  dependencies: Mapping[Port, set[str] | None],
                  inputs: Mapping[str, Sequence[str]]) -> list[Action]:
    """The Gauss-Seidel exchange among ``components`` (those at a communication point).

    ``connections``: (source component, output, target component, input), restricted to
    ``components`` by the caller or here. ``dependencies[(c, output)]``: the inputs of ``c``
    that output depends on directly; ``None`` means all of them (FMI 2.0's default).
    ``inputs[c]``: the connected inputs of c. Returns the actions in order; every component
    with connected inputs is written at least once after its last source was read.
    """
    active = list(components)
    position = {name: i for i, name in enumerate(active)}
    links = [c for c in connections if c[0] in position and c[2] in position]
    # nodes: connected outputs of active components, in component order
    nodes: list[Port] = []
    for source, output, _, _ in sorted(links, key=lambda c: position[c[0]]):
        if (source, output) not in nodes:
            nodes.append((source, output))
    feeds: dict[Port, list[Port]] = {}          # output port -> the input ports it feeds
    sources_of: dict[Port, Port] = {}           # input port -> the output port connected to it
    for source, output, target, input_name in links:
        sources_of[(target, input_name)] = (source, output)
        feeds.setdefault((source, output), []).append((target, input_name))

    def inputs_needed(node: Port) -> list[str]:
        component, _ = node
        deps = dependencies.get(node)
        connected = list(inputs.get(component, ()))
        return connected if deps is None else [i for i in connected if i in deps]

    predecessors = {node: {sources_of[(node[0], i)] for i in inputs_needed(node)
                           if (node[0], i) in sources_of and sources_of[(node[0], i)] in nodes}
                    for node in nodes}
    order = _read_order(nodes, predecessors, position)
    return _actions(order, active, feeds, inputs_needed, inputs)


def _read_order(nodes: list[Port], predecessors: dict[Port, set[Port]],
                position: dict[str, int]) -> list[Port]:
    """The outputs in an order where each comes after the outputs it depends on, keeping
    reads of one component together and otherwise the component order."""
    remaining = {node: set(preds) for node, preds in predecessors.items()}
    order: list[Port] = []
    while remaining:
        ready = [node for node in nodes if node in remaining and not remaining[node]]
        if not ready:
            cycle = sorted(f"{c}.{v}" for c, v in remaining)
            raise AlgebraicLoopError(
                "algebraic loop through direct feedthrough among " + ", ".join(cycle))
        last_component = order[-1][0] if order else None
        same = [node for node in ready if node[0] == last_component]
        chosen = same[0] if same else min(ready, key=lambda n: (position[n[0]], nodes.index(n)))
        order.append(chosen)
        del remaining[chosen]
        for preds in remaining.values():
            preds.discard(chosen)
    return order


def _actions(order: list[Port], active: list[str], feeds: dict[Port, list[Port]],
             inputs_needed, inputs: Mapping[str, Sequence[str]]) -> list[Action]:
    """Reads in ``order``, each preceded by a write of its component's inputs when a value
    it depends on changed since; then the writes still due."""
    actions: list[Action] = []
    dirty: dict[str, set[str]] = {name: set() for name in active}
    for node in order:
        component, output = node
        if dirty[component] & set(inputs_needed(node)):
            actions.append(Action("set", component))
            dirty[component].clear()
        if actions and actions[-1].kind == "get" and actions[-1].component == component:
            actions[-1].outputs.append(output)
        else:
            actions.append(Action("get", component, [output]))
        for target, input_name in feeds.get(node, []):
            dirty[target].add(input_name)
    for name in active:
        if dirty[name]:
            actions.append(Action("set", name))
    # components with inputs none of whose sources is active still need their inputs written
    # (values held from components between communication points)
    written = {a.component for a in actions if a.kind == "set"}
    for name in active:
        if inputs.get(name) and name not in written:
            actions.append(Action("set", name))
    return actions
