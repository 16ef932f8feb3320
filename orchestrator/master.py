"""Master algorithms: fixed macro step, Jacobi or Gauss-Seidel coupling, multi-rate.

Time is an integer step counter: the k-th communication point is ``t0 + k h``, never a sum of
steps, so no drift builds up; when the stop time is not a multiple of ``h`` the last step is
shortened to land on it exactly. Components step at an integer multiple ``m`` of the base
step (``Component.step_multiple``): a component is at a communication point when ``k % m ==
0`` and then steps ``m h`` (cut at the stop time). Between its points its outputs hold.

At every communication point values are exchanged, then every component at a point steps:

- **jacobi**: every component at a point is read (``fmi2GetReal``), the values go to the
  connected inputs, every input is set (``fmi2SetReal``). A direct-feedthrough output (the
  controller's ``u``) is read before its inputs are updated, so it reaches its consumers with a
  delay of one step: the classic parallel scheme, the one libcosim's fixed-step algorithm runs.
- **gauss-seidel**: values propagate in dependency order within the communication point.
  Components whose connected outputs do not depend on their inputs (the plant) are read
  first; then the others, in topological order of the connections, get their inputs set and
  are read, so a feedthrough output is computed from inputs of the same instant (no delay);
  last, the inputs of the first group are set. A cycle of feedthrough components is an
  algebraic loop and is refused. The steps themselves then run with all inputs held (zero-order
  hold), as a sampled-data system does.

Recorded rows at t_k hold the outputs with the inputs that apply from t_k: a component whose
recorded outputs depend on inputs set after it was read is read once more on recorded steps.

The hot loop allocates nothing and looks nothing up by name: value references, ctypes arrays
and the transfer plan are built once, each component gets one fmi2SetReal and one
fmi2GetReal per step (plus the recording re-read above), and FMPy's ctypes functions are
called directly (orchestrator.slave).
"""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from orchestrator.coupling import AlgebraicLoopError, plan_exchange
from orchestrator.recorder import Recorder
from orchestrator.slave import CosimError, FmuCache, Slave
from orchestrator.system import System, SystemDefinitionError

ALGORITHMS = ("jacobi", "gauss-seidel")


@dataclass
class RunResult:
    """What a run produced: the recorded rows, and the error that ended it, if any."""

    data: np.ndarray
    algorithm: str
    step_size: float
    stop_time: float
    n_steps: int
    wall_time: float
    error: CosimError | None = None
    log: dict[str, list[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.error is None


def _steps(start: float, stop: float, step: float) -> tuple[int, float]:
    """(number of full steps, length of a final shorter step or 0) from start to stop."""
    span = stop - start
    n_full = math.floor(span / step * (1.0 + 1e-12))
    remainder = span - n_full * step
    if remainder <= 1e-9 * step:
        return n_full, 0.0
    return n_full, remainder


class Master:
    """Runs a ``System`` with a fixed base step and a coupling algorithm."""

    def __init__(self, system: System, step_size: float | None = None, algorithm: str = "jacobi",
                 record: list[str] | None = None, output_interval: float | None = None,
                 init_tolerance: float = 1e-12, max_init_iterations: int = 50) -> None:
        if algorithm not in ALGORITHMS:
            raise SystemDefinitionError(
                f"unknown algorithm '{algorithm}': choose {' or '.join(ALGORITHMS)}")
        step = step_size if step_size is not None else system.step_size
        if step is None:
            raise SystemDefinitionError("no step size: give one or set it in the system "
                                        "(DefaultExperiment OSP annotation)")
        if not (step > 0.0 and math.isfinite(step)):
            raise SystemDefinitionError(f"step size {step} must be a positive number")
        if not system.components:
            raise SystemDefinitionError("the system has no components")
        for name, component in system.components.items():
            multiple = component.step_multiple
            if not isinstance(multiple, int) or isinstance(multiple, bool) or multiple < 1:
                raise SystemDefinitionError(
                    f"component '{name}': step_multiple {multiple!r} must be an integer >= 1")
        self.system = system
        self.step_size = float(step)
        self.algorithm = algorithm
        self.record_request = record
        self.output_interval = output_interval
        self.init_tolerance = init_tolerance
        self.max_init_iterations = max_init_iterations

    # -- set-up ------------------------------------------------------------------------------
    def _check_connections(self, slaves: dict[str, Slave]) -> None:
        seen_inputs = set()
        for connection in self.system.connections:
            source = slaves[connection.start_component]
            target = slaves[connection.end_component]
            out_var = source.variables.get(connection.start_variable)
            in_var = target.variables.get(connection.end_variable)
            if out_var is None:
                raise SystemDefinitionError(
                    f"connection {connection}: {connection.start_component} "
                    f"({source.md.modelName}) has no variable '{connection.start_variable}'")
            if in_var is None:
                raise SystemDefinitionError(
                    f"connection {connection}: {connection.end_component} "
                    f"({target.md.modelName}) has no variable '{connection.end_variable}'")
            if out_var.causality != "output":
                raise SystemDefinitionError(
                    f"connection {connection}: '{connection.start_variable}' is not an output "
                    f"(causality {out_var.causality})")
            if in_var.causality != "input":
                raise SystemDefinitionError(
                    f"connection {connection}: '{connection.end_variable}' is not an input "
                    f"(causality {in_var.causality})")
            key = (connection.end_component, connection.end_variable)
            if key in seen_inputs:
                raise SystemDefinitionError(f"input {key[0]}.{key[1]} is connected twice")
            seen_inputs.add(key)

    def _check_parameters(self, slaves: dict[str, Slave]) -> None:
        for name, component in self.system.components.items():
            for parameter in component.parameters:
                var = slaves[name].variables.get(parameter)
                if var is None:
                    raise SystemDefinitionError(
                        f"parameter {name}.{parameter}: {slaves[name].md.modelName} has no "
                        f"variable '{parameter}'")
                if var.causality not in ("parameter", "input") and var.initial != "exact":
                    raise SystemDefinitionError(
                        f"parameter {name}.{parameter}: causality {var.causality} cannot be set")

    def _record_columns(self, slaves: dict[str, Slave]) -> list[tuple[str, str]]:
        if self.record_request is None:
            return [(name, v.name) for name, slave in slaves.items()
                    for v in slave.md.modelVariables if v.causality == "output" and v.type == "Real"]
        columns = []
        for reference in self.record_request:
            component, _, variable = reference.partition(".")
            if component not in slaves:
                raise SystemDefinitionError(f"record {reference}: unknown component '{component}'")
            var = slaves[component].variables.get(variable)
            if var is None or var.type != "Real":
                raise SystemDefinitionError(f"record {reference}: no Real variable '{variable}'")
            columns.append((component, variable))
        return columns

    # -- the run -----------------------------------------------------------------------------
    def run(self, stop_time: float | None = None, start_time: float | None = None,
            progress: Callable[[float], None] | None = None) -> RunResult:
        """Initialise, step to the stop time, and return the recorded result.

        An FMU error or a non-finite recorded value ends the run: ``RunResult.error`` says
        which component, call and time, and ``RunResult.data`` holds the rows recorded so far.
        """
        system = self.system
        t0 = system.start_time if start_time is None else start_time
        t_stop = stop_time if stop_time is not None else system.stop_time
        if t_stop is None:
            raise SystemDefinitionError("no stop time: give one or set the DefaultExperiment")
        h = self.step_size
        if not (t_stop > t0 and math.isfinite(t_stop) and math.isfinite(t0)):
            raise SystemDefinitionError(
                f"stop time {t_stop} must be a finite time after the start time {t0}")
        if h > t_stop - t0 + 1e-12 * abs(t_stop):
            raise SystemDefinitionError(
                f"step size {h} is larger than the simulated time {t_stop - t0}")
        n_full, last_step = _steps(t0, t_stop, h)
        n_points = n_full + (1 if last_step else 0)
        if self.output_interval is None:
            interval_steps = 1
        else:
            ratio = self.output_interval / h
            interval_steps = max(1, round(ratio))
            if abs(ratio - interval_steps) > 1e-9 * max(1.0, ratio):
                raise SystemDefinitionError(
                    f"output interval {self.output_interval} is not a multiple of the step {h}")

        cache = FmuCache()
        slaves: dict[str, Slave] = {}
        wall_start = wallclock.perf_counter()
        recorder = None
        error = None
        try:
            for name, component in system.components.items():
                slaves[name] = Slave(component, cache)
            self._check_connections(slaves)
            self._check_parameters(slaves)
            columns = self._record_columns(slaves)
            names = list(slaves)
            index = {name: i for i, name in enumerate(names)}
            slave_list = [slaves[n] for n in names]
            connected_in = {n: set() for n in names}
            connected_out = {n: [] for n in names}
            for c in system.connections:
                connected_in[c.end_component].add(c.end_variable)
                if c.start_variable not in connected_out[c.start_component]:
                    connected_out[c.start_component].append(c.start_variable)
            inputs = {n: [] for n in names}
            for c in system.connections:
                if c.end_variable not in inputs[c.end_component]:
                    inputs[c.end_component].append(c.end_variable)
            outputs = {n: list(connected_out[n]) for n in names}
            for component, variable in columns:
                if variable not in outputs[component]:
                    outputs[component].append(variable)
            for n in names:
                slaves[n].prepare(inputs[n], outputs[n])
            # transfer plan: per source slave, (output index, target slave, input index)
            transfers: list[list[tuple[int, Slave, int]]] = [[] for _ in names]
            for c in system.connections:
                source = slaves[c.start_component]
                target = slaves[c.end_component]
                transfers[index[c.start_component]].append(
                    (source.output_names.index(c.start_variable), target,
                     target.input_names.index(c.end_variable)))
            record_plan = [(slaves[comp].output_values, slaves[comp].output_names.index(var),
                            slaves[comp]) for comp, var in columns]
            multiples = [system.components[n].step_multiple for n in names]

            # the exchange at a communication point, for each pattern of components at a point
            # (the patterns repeat with the least common multiple of the step multiples)
            period = math.lcm(*multiples)
            patterns = [[k % m == 0 for m in multiples] for k in range(period)]
            due_all = [True] * len(slave_list)
            exchanges = {}
            for pattern in [due_all, *patterns]:
                key = tuple(pattern)
                if key in exchanges:
                    continue
                if self.algorithm == "gauss-seidel":
                    exchanges[key] = self._gauss_seidel_exchange(slaves, names, pattern, inputs, columns)
                else:
                    exchanges[key] = (self._jacobi_exchange(slave_list, transfers, pattern), [])
            compiled = [exchanges[tuple(p)] for p in patterns]
            final_exchange = exchanges[tuple(due_all)]

            recorder = Recorder([f"{c}.{v}" for c, v in columns],
                                n_points // interval_steps + 3, interval_steps)

            # initialisation
            for slave in slave_list:
                slave.instantiate(t0, t_stop)
            for slave in slave_list:
                slave.enter_initialization_mode()
                for parameter, value in slave.component.parameters.items():
                    slave.set_start_value(parameter, value)
            self._initialize(slave_list, transfers)
            for slave in slave_list:
                slave.exit_initialization_mode()

            final_exchange[0]()
            self._record(recorder, t0, record_plan, final_exchange[1])

            # the loop: the FMI calls are the slaves' pre-bound ctypes calls (orchestrator.slave)
            stepping = [(slave._step_call, slave._step_time, slave._step_size, multiples[i], slave)
                        for i, slave in enumerate(slave_list)]
            progress_every = max(1, n_points // 100)
            single_rate = period == 1
            exchange, reread = compiled[0]
            for k in range(n_points):
                t = t0 + k * h
                k_next = k + 1
                last = k_next == n_points
                end = t_stop if last else t0 + k_next * h
                if single_rate:  # the common case, without the multi-rate bookkeeping
                    for call, step_time, step_size, _, slave in stepping:
                        step_time.value = t
                        step_size.value = end - t
                        status = call()
                        if status:
                            slave._check("fmi2DoStep", status, t)
                        slave.time = end
                else:
                    due = patterns[k % period]
                    for i, (call, step_time, step_size, m, slave) in enumerate(stepping):
                        if due[i]:
                            slave_end = t_stop if k + m >= n_points else t0 + (k + m) * h
                            step_time.value = t
                            step_size.value = slave_end - t
                            status = call()
                            if status:
                                slave._check("fmi2DoStep", status, t)
                            slave.time = slave_end
                    exchange, reread = compiled[k_next % period]
                if last:
                    exchange, reread = final_exchange
                exchange()
                if k_next % interval_steps == 0 or last:
                    self._record(recorder, end, record_plan, reread)
                if progress is not None and k_next % progress_every == 0:
                    progress(k_next / n_points)
        except CosimError as failure:
            error = failure
        finally:
            logs = {name: list(slave.log) for name, slave in slaves.items()}
            for slave in slaves.values():
                try:
                    slave.terminate()
                except Exception:
                    pass
            cache.cleanup()
        data = recorder.result() if recorder is not None else np.zeros(0, dtype=[("time", float)])
        return RunResult(data=data, algorithm=self.algorithm, step_size=h, stop_time=t_stop,
                         n_steps=n_points, wall_time=wallclock.perf_counter() - wall_start,
                         error=error, log=logs)

    def _initialize(self, slaves: list[Slave], transfers) -> None:
        """Propagate connected outputs to inputs in initialisation mode until they settle."""
        previous = None
        for _ in range(self.max_init_iterations):
            for slave in slaves:
                slave.get_outputs()
            for i, slave in enumerate(slaves):
                for out_index, target, in_index in transfers[i]:
                    target.input_values[in_index] = slave.output_values[out_index]
            for slave in slaves:
                slave.set_inputs()
            current = [v for slave in slaves for v in slave.input_values]
            if previous is not None and all(
                    abs(a - b) <= self.init_tolerance * max(1.0, abs(a))
                    for a, b in zip(current, previous)):
                return
            previous = current
        raise CosimError("system", "initialisation", None,
                         f"connected values did not settle in {self.max_init_iterations} iterations")

    @staticmethod
    def _jacobi_exchange(slaves: list[Slave], transfers, due: list[bool]):
        """Jacobi for one pattern: read every component at a point, pass values, write inputs.

        Recorded values are the ones exchanged (read before the new inputs are written), so
        no component is read twice.
        """
        reading = [(slave._get_call, slave) for slave, d in zip(slaves, due)
                   if d and slave.n_outputs]
        moves = [(slave.output_values, out_index, target.input_values, in_index)
                 for slave, targets, d in zip(slaves, transfers, due) if d
                 for out_index, target, in_index in targets]
        writing = [(slave._set_call, slave) for slave, d in zip(slaves, due) if d and slave.n_inputs]

        def exchange() -> None:
            for call, slave in reading:
                status = call()
                if status:
                    slave._check("fmi2GetReal", status, slave.time)
            for values, out_index, target_values, in_index in moves:
                target_values[in_index] = values[out_index]
            for call, slave in writing:
                status = call()
                if status:
                    slave._check("fmi2SetReal", status, slave.time)

        return exchange

    def _gauss_seidel_exchange(self, slaves: dict[str, Slave], names: list[str], due: list[bool],
                               inputs: dict[str, list[str]], columns: list[tuple[str, str]]):
        """The Gauss-Seidel exchange for one pattern of components at a point, compiled.

        Returns (exchange, reread): the exchange function, and the components to read once
        more at recorded steps because inputs their recorded outputs depend on are written
        after their last read (orchestrator.coupling plans the order).
        """
        active = [n for n, d in zip(names, due) if d]
        links = [(c.start_component, c.start_variable, c.end_component, c.end_variable)
                 for c in self.system.connections]
        dependencies = {}
        for name in active:
            md_outputs = {u.variable.name: u.dependencies for u in slaves[name].md.outputs}
            for variable in slaves[name].output_names:
                deps = md_outputs.get(variable)
                dependencies[(name, variable)] = None if deps is None else {d.name for d in deps}
        try:
            actions = plan_exchange(active, links, dependencies, inputs)
        except AlgebraicLoopError as loop:
            raise SystemDefinitionError(f"{loop}: Gauss-Seidel needs an order; use jacobi") from None
        recorded = {n: [v for c, v in columns if c == n] for n in names}
        # which inputs of each component are written after its last read
        last_get = {}
        for i, action in enumerate(actions):
            if action.kind == "get":
                last_get[action.component] = i
        late = {n: set() for n in active}
        for i, action in enumerate(actions):
            if action.kind == "get":
                for link in links:
                    if link[0] == action.component and link[1] in action.outputs \
                            and link[2] in late and i > last_get.get(link[2], -1):
                        late[link[2]].add(link[3])
        reread = []
        for n in active:
            deps_of_recorded = set()
            for variable in recorded[n]:
                deps = dependencies.get((n, variable), None)
                deps_of_recorded |= set(inputs[n]) if deps is None else deps
            if recorded[n] and (n not in last_get or late[n] & deps_of_recorded):
                reread.append(slaves[n])
        merged = {n for n in active if n in last_get and slaves[n] not in reread}
        steps = []
        for i, action in enumerate(actions):
            slave = slaves[action.component]
            if action.kind == "set":
                steps.append((slave.set_inputs, None, ()))
                continue
            full = action.component in merged and i == last_get[action.component]
            if full:
                read, values = slave.get_outputs, slave.output_values
                index_of = slave.output_names.index
            else:
                read, values = slave.make_subset_reader(action.outputs)
                index_of = action.outputs.index
            transfers = []
            for link in links:
                if link[0] == action.component and link[1] in action.outputs:
                    target = slaves[link[2]]
                    transfers.append((index_of(link[1]), target.input_values,
                                      target.input_names.index(link[3])))
            steps.append((read, values, tuple(transfers)))

        def exchange() -> None:
            for read, values, transfers in steps:
                read()
                for value_index, target_values, input_index in transfers:
                    target_values[input_index] = values[value_index]

        return exchange, reread

    @staticmethod
    def _record(recorder: Recorder, t: float, plan, reread: list[Slave]) -> None:
        for slave in reread:
            slave.get_outputs()
        values = [array[i] for array, i, _ in plan]
        total = sum(values)
        if total - total != 0.0:  # a NaN or an infinity among them (or an overflowing sum)
            for (_, i, slave), value in zip(plan, values):
                if value - value != 0.0:
                    raise CosimError(slave.name, "output check", t,
                                     f"{slave.output_names[i]} = {value} is not finite")
        recorder.record(t, values)
