"""The coupling algorithms as compiled exchanges: what the master does at a communication
point, for Jacobi and Gauss-Seidel, and the initialisation of connected values.

An exchange is a function without arguments that reads outputs, moves values and writes
inputs through the instances' hot-path interface (flexcosim.master.fmu_instance); it is built once per
pattern of components at a point (multi-rate) from the wiring, with the Gauss-Seidel order
planned by flexcosim.master.coupling; the same actions are kept as data (``Op``) for the
compiled stepping core (flexcosim.master.compiled_core). The semantics are in docs/cosimulation.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from flexcosim.master.coupling import AlgebraicLoopError, plan_exchange
from flexcosim.master.extrapolation import Extrapolator
from flexcosim.master.fmu_instance import CosimError, FmuInstance
from flexcosim.master.input_derivatives import input_derivatives as derivative_setters
from flexcosim.master.wiring import Transfer, Wiring
from flexcosim.system.model import Connection, SystemDefinitionError

Exchange = Callable[[], None]


@dataclass(frozen=True)
class Op:
    """One action of an exchange as data, for the compiled stepping core: "get" (one
    fmi2GetReal of ``refs`` into ``values``), "set" (the instance's connected inputs, recorded
    first by its extrapolator if it has one), "move" (``values[index]`` into
    ``target[target_index]``), and for an extrapolated instance "record" (its inputs kept as a
    point, no FMI call), "serve" (the means over the coming step set) and "predict" (the
    polynomial's value at the instance's time set, once it has a point)."""

    kind: str
    instance: FmuInstance | None = None
    refs: object = None
    values: object = None
    index: int = 0
    target: object = None
    target_index: int = 0


@dataclass
class CompiledExchange:
    """An exchange: the Python function, the instances to re-read on recorded steps, and
    the same actions as data (``ops``)."""

    run: Exchange
    reread: list[FmuInstance]
    ops: list[Op]


def _get(instance: FmuInstance) -> Op:
    return Op("get", instance, instance.output_refs, instance.output_values)


def initialise(instances: list[FmuInstance], transfers: list[list[Transfer]], tolerance: float,
               max_iterations: int) -> None:
    """Propagate connected outputs to inputs in initialisation mode until they settle."""
    previous = None
    for _ in range(max_iterations):
        for instance in instances:
            instance.get_outputs()
        for instance, targets in zip(instances, transfers):
            for out_index, target, in_index in targets:
                target.input_values[in_index] = instance.output_values[out_index]
        for instance in instances:
            instance.set_inputs()
        current = [v for instance in instances for v in instance.input_values]
        if previous is not None and all(abs(a - b) <= tolerance * max(1.0, abs(a))
                                        for a, b in zip(current, previous)):
            return
        previous = current
    raise CosimError("system", "initialisation", None,
                     f"connected values did not settle in {max_iterations} iterations")


#: per instance (by id) what wraps its set call: its input extrapolator (empty for order 0,
#: flexcosim.master.extrapolation) or its input derivatives (flexcosim.input_derivatives)
Extrapolators = dict[int, Extrapolator]


def _set_call(instance: FmuInstance, extrapolators: Extrapolators | None) -> Callable[[], int]:
    """The instance's set call, through its extrapolator when there is one."""
    extrapolator = (extrapolators or {}).get(id(instance))
    return instance.set_inputs_call if extrapolator is None else \
        extrapolator.wrap(instance.set_inputs_call)


def _extrapolator(instance: FmuInstance, extrapolators: Extrapolators | None) -> Extrapolator | None:
    """The instance's input extrapolator (not input derivatives), if it has inputs and one."""
    found = (extrapolators or {}).get(id(instance))
    return found if isinstance(found, Extrapolator) and instance.n_inputs else None


def _checked(call: Callable[[], int], instance: FmuInstance) -> Callable[[], None]:
    """A set call whose status is checked (fmi2SetReal at the instance's time)."""

    def set_inputs() -> None:
        status = call()
        if status:
            instance.check("fmi2SetReal", status, instance.time)

    return set_inputs


def _set_inputs(instance: FmuInstance, extrapolators: Extrapolators | None) -> Callable[[], None]:
    """``instance.set_inputs`` (status checked): the exchanged values, recorded first by an
    input extrapolator (whose means are set by ``serve`` at the end of the exchange), or
    through the input derivatives' setter."""
    if id(instance) not in (extrapolators or {}) or not instance.n_inputs:
        return instance.set_inputs
    extrapolator = _extrapolator(instance, extrapolators)
    if extrapolator is not None:
        return _checked(extrapolator.recording(instance.set_inputs_call), instance)
    return _checked(_set_call(instance, extrapolators), instance)


def jacobi_exchange(wiring: Wiring, due: list[bool],
                    extrapolators: Extrapolators | None = None) -> CompiledExchange:
    """Jacobi for one pattern: read every component at a point, pass values, write inputs.

    Recorded values are the ones exchanged (read before the new inputs are written), so no
    component is read again for recording: ``reread`` is empty. ``extrapolators``: the
    instances whose inputs are extrapolated (none by default); their inputs first take the
    polynomial's value at the end of the step just made, so that their outputs are read at
    the current inputs' prediction, not at the means they held (flexcosim.master.extrapolation),
    and after the exchange the means over the coming step.
    """
    instances = wiring.instances
    read = [i for i, d in zip(instances, due) if d and i.n_outputs]
    written = [i for i, d in zip(instances, due) if d and i.n_inputs]
    extrapolated = [i for i in written if _extrapolator(i, extrapolators) is not None]
    predicting = [(_extrapolator(i, extrapolators).predict(i.set_inputs_call), i)
                  for i in extrapolated]
    reading = [(i.get_outputs_call, i) for i in read]
    moves = [(source.output_values, out_index, target.input_values, in_index)
             for source, targets, d in zip(instances, wiring.transfers, due) if d
             for out_index, target, in_index in targets]
    writing = [(_set_call(i, extrapolators), i) for i in written]
    ops = ([Op("predict", i) for i in extrapolated] + [_get(i) for i in read]
           + [Op("move", None, None, *move) for move in moves]
           + [op for i in written for op in ((Op("record", i), Op("serve", i))
                                             if i in extrapolated else (Op("set", i),))])

    def exchange() -> None:
        for call, instance in predicting:
            status = call()
            if status:
                instance.check("fmi2SetReal", status, instance.time)
        for call, instance in reading:
            status = call()
            if status:
                instance.check("fmi2GetReal", status, instance.time)
        for values, out_index, target_values, in_index in moves:
            target_values[in_index] = values[out_index]
        for call, instance in writing:
            status = call()
            if status:
                instance.check("fmi2SetReal", status, instance.time)

    return CompiledExchange(exchange, [], ops)


def _dependencies(wiring: Wiring, active: list[str]) -> dict[tuple[str, str], set[str] | None]:
    """Per read output of the active components: the inputs it depends on (None: all)."""
    dependencies: dict[tuple[str, str], set[str] | None] = {}
    for name in active:
        instance = wiring.by_name[name]
        declared = {u.variable.name: u.dependencies for u in instance.md.outputs}
        for variable in instance.output_names:
            deps = declared.get(variable)
            dependencies[(name, variable)] = None if deps is None else {d.name for d in deps}
    return dependencies


def _rereads(wiring: Wiring, active: list[str], actions, links, dependencies) -> list[FmuInstance]:
    """The components whose recorded outputs depend on inputs written after their last read
    (or that are never read in the exchange): read once more at recorded steps."""
    last_get = {a.component: i for i, a in enumerate(actions) if a.kind == "get"}
    late: dict[str, set[str]] = {n: set() for n in active}
    for i, action in enumerate(actions):
        if action.kind == "get":
            for link in links:
                if link[0] == action.component and link[1] in action.outputs \
                        and link[2] in late and i > last_get.get(link[2], -1):
                    late[link[2]].add(link[3])
    reread = []
    for n in active:
        recorded = [v for c, v in wiring.columns if c == n]
        deps_of_recorded: set[str] = set()
        for variable in recorded:
            deps = dependencies.get((n, variable), None)
            deps_of_recorded |= set(wiring.inputs[n]) if deps is None else deps
        if recorded and (n not in last_get or late[n] & deps_of_recorded):
            reread.append(wiring.by_name[n])
    return reread


def _reads_then_means(reread: list[FmuInstance], served: list[FmuInstance],
                      extrapolators: Extrapolators | None) -> list[tuple]:
    """The end of a Gauss-Seidel exchange with extrapolation, as its steps: the components to
    re-read read at the exchanged inputs, then the means over the coming step set."""
    steps: list[tuple] = [(instance.get_outputs, None, ()) for instance in reread]
    for instance in served:
        serve = _extrapolator(instance, extrapolators).serve(instance.set_inputs_call)
        steps.append((_checked(serve, instance), None, ()))
    return steps


def gauss_seidel_exchange(wiring: Wiring, connections: list[Connection],
                          due: list[bool],
                          extrapolators: Extrapolators | None = None) -> CompiledExchange:
    """The Gauss-Seidel exchange for one pattern of components at a point, compiled.

    Returns (exchange, reread): the exchange function, and the instances to read once more
    at recorded steps (``_rereads``); flexcosim.master.coupling plans the order.
    ``extrapolators``: the instances whose inputs are extrapolated (none by default). Their
    inputs are set to the exchanged values, so that every output is read at them; the
    instances to re-read are read at every point, and the means over the coming step set
    last (flexcosim.master.extrapolation), so ``reread`` is then empty.
    """
    active = [n for n, d in zip(wiring.names, due) if d]
    links = [(c.start_component, c.start_variable, c.end_component, c.end_variable)
             for c in connections]
    dependencies = _dependencies(wiring, active)
    try:
        actions = plan_exchange(active, links, dependencies, wiring.inputs)
    except AlgebraicLoopError as loop:
        raise SystemDefinitionError(f"{loop}: Gauss-Seidel needs an order; use jacobi") from None
    reread = _rereads(wiring, active, actions, links, dependencies)
    served = [wiring.by_name[a.component] for a in actions if a.kind == "set"
              and _extrapolator(wiring.by_name[a.component], extrapolators) is not None]
    last_get = {a.component: i for i, a in enumerate(actions) if a.kind == "get"}
    merged = {n for n in active if n in last_get and wiring.by_name[n] not in reread}
    steps = []
    ops = []
    for i, action in enumerate(actions):
        instance = wiring.by_name[action.component]
        if action.kind == "set":
            steps.append((_set_inputs(instance, extrapolators), None, ()))
            ops.append(Op("set", instance))
            continue
        if action.component in merged and i == last_get[action.component]:
            read, values, refs = instance.get_outputs, instance.output_values, instance.output_refs
            index_of = instance.output_names.index
        else:
            read, values, refs = instance.make_subset_reader(action.outputs)
            index_of = action.outputs.index
        ops.append(Op("get", instance, refs, values))
        transfers = []
        for link in links:
            if link[0] == action.component and link[1] in action.outputs:
                target = wiring.by_name[link[2]]
                transfers.append((index_of(link[1]), target.input_values,
                                  target.input_names.index(link[3])))
        ops += [Op("move", None, None, values, *transfer) for transfer in transfers]
        steps.append((read, values, tuple(transfers)))
    if served:  # the rows' values at the exchanged inputs, then the means for the step
        steps += _reads_then_means(reread, served, extrapolators)
        ops += [_get(i) for i in reread] + [Op("serve", i) for i in served]
        reread = []

    def exchange() -> None:
        for read, values, transfers in steps:
            read()
            for value_index, target_values, input_index in transfers:
                target_values[input_index] = values[value_index]

    return CompiledExchange(exchange, reread, ops)


#: The most components with a step of their own (a multiple > 1 of the base step) a system
#: may have: the exchanges are compiled for every pattern of them at a point, 2**n.
MAX_MULTI_RATE = 10


@dataclass
class Schedule:
    """The exchange after each base step: ``after[pattern(k)]`` after step k-1 ends at a point
    k, ``final`` at the stop time and at the start (every component at a point).

    A pattern is which of the multi-rate components (``rates``: (bit, multiple), a multiple
    > 1 each) are at a point at k: the bits of those whose multiple divides k. It is computed
    from k, so nothing grows with the multiples (their least common multiple may be huge).
    """

    rates: list[tuple[int, int]]       # (bit of the pattern, multiple) of each multi-rate one
    due: list[list[bool]]              # per pattern: is each instance at a point?
    after: list[CompiledExchange]      # per pattern
    final: CompiledExchange
    #: per instance (by id) its input extrapolator (the compiled core keeps their twins)
    extrapolators: dict[int, Extrapolator] = field(default_factory=dict)

    def pattern(self, k: int) -> int:
        """The pattern of components at the point ``k`` (an index into ``due``, ``after``)."""
        mask = 0
        for bit, multiple in self.rates:
            if k % multiple == 0:
                mask |= bit
        return mask


def schedule(wiring: Wiring, connections: list[Connection], algorithm: str,
             extrapolation: int = 0, step: float = 0.0, stop: float = 0.0,
             input_derivatives: bool = False) -> Schedule:
    """Compile the exchange of every pattern of components at a point, once.

    ``extrapolation`` K > 0: every instance with connected inputs gets them extrapolated
    with a polynomial of degree K over the macro ``step`` (flexcosim.master.extrapolation; one
    rate only: multi-rate components are refused). ``input_derivatives``: the instances that
    declare canInterpolateInputs get their inputs' derivatives after each set
    (flexcosim.input_derivatives; one rate only, not with extrapolation).
    """
    multi = [i for i, m in enumerate(wiring.multiples) if m > 1]
    if len(multi) > MAX_MULTI_RATE:
        raise SystemDefinitionError(f"{len(multi)} components have a step of their own; at most "
                                    f"{MAX_MULTI_RATE} may")
    extrapolators: Extrapolators = {}
    if extrapolation:
        if multi:
            raise SystemDefinitionError(
                f"--extrapolation {extrapolation} with multi-rate components (step multiples "
                f"{wiring.multiples}) is not supported: every component must step every macro step")
        extrapolators = {id(i): Extrapolator(i, extrapolation, step, stop)
                         for i in wiring.instances if i.n_inputs}
    if input_derivatives:
        if multi or extrapolation:
            raise SystemDefinitionError(
                "--input-derivatives needs every component to step every macro step and no "
                f"--extrapolation (step multiples {wiring.multiples}, extrapolation {extrapolation})")
        extrapolators = derivative_setters(wiring.instances, wiring.transfers)
    rates = [(1 << b, wiring.multiples[i]) for b, i in enumerate(multi)]
    bit_of = {i: 1 << b for b, i in enumerate(multi)}
    patterns = [[i not in bit_of or bool(mask & bit_of[i]) for i in range(len(wiring.multiples))]
                for mask in range(1 << len(multi))]
    compiled: dict[tuple[bool, ...], CompiledExchange] = {}
    for pattern in patterns:
        key = tuple(pattern)
        if key not in compiled:
            compiled[key] = (
                gauss_seidel_exchange(wiring, connections, pattern, extrapolators)
                if algorithm == "gauss-seidel" else jacobi_exchange(wiring, pattern, extrapolators))
    return Schedule(rates, patterns, [compiled[tuple(p)] for p in patterns],
                    compiled[tuple(patterns[-1])],
                    {} if input_derivatives else extrapolators)
