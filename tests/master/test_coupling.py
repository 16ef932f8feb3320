"""The Gauss-Seidel exchange plan (flexcosim.master.coupling.plan_exchange): pure, no FMI.

A plan is a sequence of reads ("get" some outputs of a component) and writes ("set" all its
connected inputs from the values last read of their sources). What makes a plan right is
checked by ``check_plan`` below, independently of how plan_exchange finds it:

1. every connected output of an active component is read;
2. every read of an output happens after each input it depends on (directly) was written
   with the final value of its source: the source's last read comes before the component's
   last write before this read (so the value read is that of the inputs of the same instant);
3. every input with an active source is written after that source's last read (the steps
   then run with up-to-date inputs);
4. every active component with connected inputs is written at least once.
"""

from __future__ import annotations

import itertools
import random

import pytest

from flexcosim.master.coupling import Action, AlgebraicLoopError, plan_exchange

# Example 1: reference -> controller <-> plant, with the dependencies the FMUs declare in
# ModelStructure (controller: u on y, r, dr, ddr; plant: theta on nothing, tau_applied on tau).
EXAMPLE1_CONNECTIONS = [
    ("reference", "r", "controller", "r"),
    ("reference", "dr", "controller", "dr"),
    ("reference", "ddr", "controller", "ddr"),
    ("plant", "theta", "controller", "y"),
    ("plant", "tau_applied", "controller", "tau_applied"),
    ("controller", "u", "plant", "tau"),
]
EXAMPLE1_DEPENDENCIES: dict[tuple[str, str], set[str] | None] = {
    ("reference", "r"): set(),
    ("reference", "dr"): set(),
    ("reference", "ddr"): set(),
    ("controller", "u"): {"y", "r", "dr", "ddr"},
    ("plant", "theta"): set(),
    ("plant", "tau_applied"): {"tau"},
}
EXAMPLE1_INPUTS = {"reference": [], "controller": ["r", "dr", "ddr", "y", "tau_applied"],
                   "plant": ["tau"]}


def inputs_of(connections) -> dict[str, list[str]]:
    inputs: dict[str, list[str]] = {}
    for _, _, target, name in connections:
        inputs.setdefault(target, [])
        if name not in inputs[target]:
            inputs[target].append(name)
    return inputs


def check_plan(actions: list[Action], active: list[str], connections, dependencies,
               inputs) -> None:
    """Assert the four properties of the module docstring."""
    links = [c for c in connections if c[0] in active and c[2] in active]
    source_of = {(t, i): (s, o) for s, o, t, i in links}
    gets = [(n, a.component, o) for n, a in enumerate(actions) if a.kind == "get" for o in a.outputs]
    sets = [(n, a.component) for n, a in enumerate(actions) if a.kind == "set"]
    last_read = {}
    for n, component, output in gets:
        last_read[(component, output)] = n
    # 1. every connected output of an active component is read
    for s, o, _, _ in links:
        assert (s, o) in last_read, f"{s}.{o} is never read"
    # 2. reads after the inputs they depend on were written with final source values
    for n, component, output in gets:
        deps = dependencies.get((component, output))
        needed = list(inputs.get(component, [])) if deps is None else sorted(deps)
        for name in needed:
            source = source_of.get((component, name))
            if source is None:
                continue  # not connected, or its source is not at this point: value held
            writes_before = [m for m, c in sets if c == component and m < n]
            assert writes_before, f"{component}.{output} read before {component}.{name} was written"
            assert last_read[source] < writes_before[-1], (
                f"{component}.{output} read with {component}.{name} written before the last "
                f"read of its source {source[0]}.{source[1]}")
    # 3. every input written after its source's last read
    for (target, name), source in source_of.items():
        writes = [m for m, c in sets if c == target]
        assert writes and writes[-1] > last_read[source], (
            f"{target}.{name} not written after the last read of {source[0]}.{source[1]}")
    # 4. every active component with connected inputs is written
    for component in active:
        if inputs.get(component):
            assert any(c == component for _, c in sets), f"{component}'s inputs never written"


# --------------------------------------------------------------------------------------------
# Example 1
# --------------------------------------------------------------------------------------------

def test_example1_plan_is_the_expected_order() -> None:
    """plant(theta), reference(r, dr, ddr) -> set controller -> controller(u) -> set plant ->
    plant(tau_applied) -> set controller: the plant is read twice and no loop is reported
    although plant and controller feed each other (dependencies are per variable)."""
    actions = plan_exchange(["reference", "controller", "plant"], EXAMPLE1_CONNECTIONS,
                            EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
    summary = [(a.kind, a.component, sorted(a.outputs)) for a in actions]
    # the two state-only reads (reference, plant.theta) may come in either order
    assert sorted(summary[:2]) == [("get", "plant", ["theta"]),
                                   ("get", "reference", ["ddr", "dr", "r"])]
    assert summary[2:] == [
        ("set", "controller", []),
        ("get", "controller", ["u"]),
        ("set", "plant", []),
        ("get", "plant", ["tau_applied"]),
        ("set", "controller", []),
    ]
    check_plan(actions, ["reference", "controller", "plant"], EXAMPLE1_CONNECTIONS,
               EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)


@pytest.mark.parametrize("order", list(itertools.permutations(["reference", "controller", "plant"])))
def test_example1_plan_is_valid_in_any_component_order(order: tuple[str, ...]) -> None:
    actions = plan_exchange(list(order), EXAMPLE1_CONNECTIONS, EXAMPLE1_DEPENDENCIES,
                            EXAMPLE1_INPUTS)
    check_plan(actions, list(order), EXAMPLE1_CONNECTIONS, EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
    # the controller's u is read exactly once, after y = theta of the same instant was written
    assert sum(a.kind == "get" and "u" in a.outputs for a in actions) == 1


def test_example1_multirate_patterns() -> None:
    """Between the controller's points (controller not active) nothing of the plant is read
    for the exchange, but its held input tau is still written; at a point of the controller
    alone its held inputs are written."""
    plant_and_reference = plan_exchange(["reference", "plant"], EXAMPLE1_CONNECTIONS,
                                        EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
    assert [(a.kind, a.component) for a in plant_and_reference] == [("set", "plant")]
    controller_alone = plan_exchange(["controller"], EXAMPLE1_CONNECTIONS,
                                     EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
    assert [(a.kind, a.component) for a in controller_alone] == [("set", "controller")]


# --------------------------------------------------------------------------------------------
# Algebraic loops and default dependencies
# --------------------------------------------------------------------------------------------

def test_true_algebraic_loop_is_refused_naming_the_variables() -> None:
    """If the controller's u also depended on its tau_applied input, u -> plant.tau ->
    tau_applied -> controller.tau_applied -> u would be a cycle of direct feedthrough."""
    dependencies = dict(EXAMPLE1_DEPENDENCIES)
    dependencies[("controller", "u")] = {"y", "r", "dr", "ddr", "tau_applied"}
    with pytest.raises(AlgebraicLoopError) as info:
        plan_exchange(["reference", "controller", "plant"], EXAMPLE1_CONNECTIONS, dependencies,
                      EXAMPLE1_INPUTS)
    message = str(info.value)
    assert "algebraic loop" in message
    assert "controller.u" in message and "plant.tau_applied" in message
    assert "reference" not in message  # the reference is upstream of the loop, not in it


def test_two_component_feedthrough_loop() -> None:
    connections = [("a", "y", "b", "u"), ("b", "y", "a", "u")]
    dependencies = {("a", "y"): {"u"}, ("b", "y"): {"u"}}
    with pytest.raises(AlgebraicLoopError, match=r"a\.y.*b\.y"):
        plan_exchange(["a", "b"], connections, dependencies, inputs_of(connections))
    # the same loop through a component whose output depends on its state only is fine
    dependencies[("b", "y")] = set()
    actions = plan_exchange(["a", "b"], connections, dependencies, inputs_of(connections))
    check_plan(actions, ["a", "b"], connections, dependencies, inputs_of(connections))
    assert [(a.kind, a.component) for a in actions] == [("get", "b"), ("set", "a"), ("get", "a"),
                                                        ("set", "b")]


def test_dependencies_none_mean_all_inputs() -> None:
    """FMI 2.0: an output without a dependencies attribute depends on every input.

    a.x -> b.i1, b.y -> c.j, c.w -> b.i2 with c.w depending on j: if b.y depends on i1 only,
    the order a.x, b.y, c.w exists; with dependencies None, b.y also depends on i2, which
    depends on b.y through c: a loop. And for Example 1 with None for the plant's theta, the
    plant-controller loop becomes algebraic."""
    connections = [("a", "x", "b", "i1"), ("b", "y", "c", "j"), ("c", "w", "b", "i2")]
    inputs = inputs_of(connections)
    dependencies = {("a", "x"): set(), ("b", "y"): {"i1"}, ("c", "w"): {"j"}}
    actions = plan_exchange(["a", "b", "c"], connections, dependencies, inputs)
    check_plan(actions, ["a", "b", "c"], connections, dependencies, inputs)
    dependencies[("b", "y")] = None
    with pytest.raises(AlgebraicLoopError, match=r"b\.y"):
        plan_exchange(["a", "b", "c"], connections, dependencies, inputs)
    # None on an output of a component whose inputs are all fed by state-only outputs: no loop,
    # and the read waits for every input
    dependencies = {("a", "x"): set(), ("b", "y"): None, ("c", "w"): set()}
    actions = plan_exchange(["a", "b", "c"], connections, dependencies, inputs)
    check_plan(actions, ["a", "b", "c"], connections, dependencies, inputs)
    read_y = next(n for n, a in enumerate(actions) if a.kind == "get" and "y" in a.outputs)
    read_x = next(n for n, a in enumerate(actions) if a.kind == "get" and "x" in a.outputs)
    read_w = next(n for n, a in enumerate(actions) if a.kind == "get" and "w" in a.outputs)
    assert read_y > read_x and read_y > read_w

    example = dict(EXAMPLE1_DEPENDENCIES)
    example[("plant", "theta")] = None
    with pytest.raises(AlgebraicLoopError, match=r"plant\.theta"):
        plan_exchange(["reference", "controller", "plant"], EXAMPLE1_CONNECTIONS, example,
                      EXAMPLE1_INPUTS)


def test_missing_dependency_entry_means_all_inputs() -> None:
    """An output absent from ``dependencies`` is treated like None (depends on all inputs)."""
    dependencies = {k: v for k, v in EXAMPLE1_DEPENDENCIES.items() if k != ("plant", "theta")}
    with pytest.raises(AlgebraicLoopError):
        plan_exchange(["reference", "controller", "plant"], EXAMPLE1_CONNECTIONS, dependencies,
                      EXAMPLE1_INPUTS)


# --------------------------------------------------------------------------------------------
# Random systems: a plan exists exactly when the variable-level graph has no cycle
# --------------------------------------------------------------------------------------------

def has_cycle(connections, dependencies, inputs) -> bool:
    """Cycle in the graph output -> output (o1 feeds an input that o2 depends on), by DFS."""
    source_of = {(t, i): (s, o) for s, o, t, i in connections}
    nodes = {(s, o) for s, o, _, _ in connections}
    predecessors = {}
    for component, output in nodes:
        deps = dependencies.get((component, output))
        needed = inputs.get(component, []) if deps is None else deps
        predecessors[(component, output)] = [source_of[(component, i)] for i in needed
                                             if (component, i) in source_of]
    state: dict = {}

    def visit(node) -> bool:
        state[node] = "open"
        for previous in predecessors[node]:
            if state.get(previous) == "open" or (previous not in state and visit(previous)):
                return True
        state[node] = "done"
        return False

    return any(node not in state and visit(node) for node in sorted(nodes))


def random_system(rng: random.Random):
    n_components = rng.randint(2, 5)
    names = [f"c{i}" for i in range(n_components)]
    outputs = {n: [f"y{j}" for j in range(rng.randint(1, 3))] for n in names}
    ins = {n: [f"u{j}" for j in range(rng.randint(0, 3))] for n in names}
    connections = []
    for target in names:
        for name in ins[target]:
            if rng.random() < 0.8:
                source = rng.choice([n for n in names if n != target] or names)
                connections.append((source, rng.choice(outputs[source]), target, name))
    dependencies = {}
    for component in names:
        for output in outputs[component]:
            if rng.random() < 0.15:
                dependencies[(component, output)] = None
            else:
                dependencies[(component, output)] = {i for i in ins[component] if rng.random() < 0.3}
    return names, connections, dependencies, inputs_of(connections)


def test_random_systems_plan_iff_no_cycle() -> None:
    rng = random.Random(20240611)
    planned = refused = 0
    for _ in range(400):
        names, connections, dependencies, inputs = random_system(rng)
        active = rng.sample(names, rng.randint(1, len(names)))
        links = [c for c in connections if c[0] in active and c[2] in active]
        if has_cycle(links, dependencies, inputs):
            with pytest.raises(AlgebraicLoopError):
                plan_exchange(active, connections, dependencies, inputs)
            refused += 1
        else:
            actions = plan_exchange(active, connections, dependencies, inputs)
            check_plan(actions, active, connections, dependencies, inputs)
            planned += 1
    assert planned > 100 and refused > 20  # both branches really exercised


def test_the_checker_rejects_wrong_plans() -> None:
    """check_plan is not vacuous: the Jacobi order (read everything, then write everything)
    reads u before y of the same instant is written, and a plan that ends before the
    controller gets the new tau_applied leaves an input stale."""
    active = ["reference", "controller", "plant"]
    jacobi = [Action("get", "reference", ["r", "dr", "ddr"]), Action("get", "controller", ["u"]),
              Action("get", "plant", ["theta", "tau_applied"]), Action("set", "reference"),
              Action("set", "controller"), Action("set", "plant")]
    with pytest.raises(AssertionError, match=r"controller\.u read"):
        check_plan(jacobi, active, EXAMPLE1_CONNECTIONS, EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
    good = plan_exchange(active, EXAMPLE1_CONNECTIONS, EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
    with pytest.raises(AssertionError, match="tau_applied not written after"):
        check_plan(good[:-1], active, EXAMPLE1_CONNECTIONS, EXAMPLE1_DEPENDENCIES, EXAMPLE1_INPUTS)
