"""The compiled stepping core: flexcosim/master/compiled_core.c, built with the system C compiler into a
cache folder on first use and called through ctypes once per chunk of steps.

``CompiledLoop`` runs the same loop as ``flexcosim.master.stepping.SteppingLoop`` (same
operations in the same order, so bit-identical results) on the FMUs' own fmi2 functions,
taken from the instances FMPy loaded, instantiated and initialised. Between chunks it
appends the recorded rows to the recorder, reports progress and honours a stop request;
a failure in C comes back as the call, the instance and the time, and is raised as the
Python loop raises it. Without a C compiler, ``available()`` is False and the master keeps
the Python loop (docs/cosimulation.md).
"""

from __future__ import annotations

import ctypes
import os
import tempfile
import threading
from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path

from flexcosim.c_toolchain import c_compiler, compiler_name, fmi_headers
from flexcosim.cache import cache_folder, fallback_root, sha256  # not hashlib: its OpenSSL costs 15 ms
from flexcosim.master.exchange import CompiledExchange, Schedule
from flexcosim.master.extrapolation import Extrapolator
from flexcosim.master.fmu_instance import CosimError, FmuInstance
from flexcosim.master.recorder import Recorder
from flexcosim.master.stepping import LoopState, RunInterruptedError, StopRequest, TimeGrid

SOURCE = Path(__file__).with_name("compiled_core.c")
SOURCES = (SOURCE, Path(__file__).with_name("csv_format.c"))  # the stepping loop, the CSV text
FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
CALLS = {1: "fmi2DoStep", 2: "fmi2GetReal", 3: "fmi2SetReal"}
OUTPUT_CHECK = 4
KIND = {"get": 0, "set": 1, "move": 2, "record": 3, "serve": 4, "predict": 5}


class CoreUnavailableError(RuntimeError):
    """No C compiler, or the core did not compile: the Python loop is the fallback."""


class _Extrapolator(ctypes.Structure):
    _fields_ = [("order", ctypes.c_int), ("count", ctypes.c_int), ("step", ctypes.c_double),
                ("stop", ctypes.c_double), ("times", ctypes.c_double * 3),
                ("values", ctypes.c_void_p), ("scratch", ctypes.c_void_p)]


class _Instance(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("get_real", ctypes.c_void_p), ("set_real", ctypes.c_void_p),
                ("input_refs", ctypes.c_void_p), ("n_inputs", ctypes.c_size_t),
                ("input_values", ctypes.c_void_p), ("output_refs", ctypes.c_void_p),
                ("n_outputs", ctypes.c_size_t), ("output_values", ctypes.c_void_p),
                ("multiple", ctypes.c_longlong), ("time", ctypes.c_double),
                ("extrapolator", ctypes.POINTER(_Extrapolator))]


class _Op(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("instance", ctypes.c_int), ("refs", ctypes.c_void_p),
                ("n", ctypes.c_size_t), ("values", ctypes.c_void_p), ("index", ctypes.c_size_t),
                ("target", ctypes.c_void_p), ("target_index", ctypes.c_size_t)]


class _Exchange(ctypes.Structure):
    _fields_ = [("ops", ctypes.POINTER(_Op)), ("n_ops", ctypes.c_size_t),
                ("reread", ctypes.POINTER(ctypes.c_int)), ("n_reread", ctypes.c_size_t)]


class _Plan(ctypes.Structure):
    _fields_ = [("instances", ctypes.POINTER(_Instance)), ("n_rates", ctypes.c_longlong),
                ("rate_multiples", ctypes.POINTER(ctypes.c_longlong)),
                ("stepping", ctypes.POINTER(ctypes.c_int)),
                ("stepping_start", ctypes.POINTER(ctypes.c_size_t)),
                ("after", ctypes.POINTER(_Exchange)), ("final", ctypes.POINTER(_Exchange)),
                ("columns", ctypes.POINTER(ctypes.c_void_p)), ("n_columns", ctypes.c_size_t),
                ("t0", ctypes.c_double), ("h", ctypes.c_double), ("t_stop", ctypes.c_double),
                ("n_points", ctypes.c_longlong), ("sample_every", ctypes.c_longlong)]


class _Outcome(ctypes.Structure):
    _fields_ = [("call", ctypes.c_int), ("instance", ctypes.c_int), ("status", ctypes.c_int),
                ("time", ctypes.c_double), ("steps_done", ctypes.c_longlong),
                ("rows", ctypes.c_longlong)]


def cache_dir() -> Path:
    """Where the compiled core is kept (flexcosim.cache: the one cache folder)."""

    return cache_folder("core")


def ryu_tables() -> str:
    """The two tables of 128-bit multipliers of the Ryu shortest-digits algorithm (5^-q and
    5^i, scaled to 125 bits, exact: Python integers), as C for csv_format.c."""
    def pair(value: int) -> str:
        return f"{{{value & ((1 << 64) - 1)}ull, {value >> 64}ull}}"

    inverse = [pair((1 << (5 ** q).bit_length() - 1 + 125) // 5 ** q + 1) for q in range(342)]
    powers = [pair(5 ** i >> (5 ** i).bit_length() - 125 if (5 ** i).bit_length() >= 125
                   else 5 ** i << 125 - (5 ** i).bit_length()) for i in range(326)]
    return ("#include <stdint.h>\n"
            "static const uint64_t FC_POW5_INV_SPLIT[342][2] = {\n" + ",\n".join(inverse) + "};\n"
            "static const uint64_t FC_POW5_SPLIT[326][2] = {\n" + ",\n".join(powers) + "};\n")


@lru_cache(maxsize=1)
def _library() -> ctypes.PyDLL:
    """The compiled core, built once per source version and compiler into the cache."""
    compiler = c_compiler()
    if compiler is None:
        raise CoreUnavailableError(f"no C compiler ('{compiler_name()}' not found)")
    source = b"".join(path.read_bytes() for path in SOURCES)
    digest = sha256(source + " ".join((compiler, *FLAGS)).encode()).hexdigest()[:16]
    target = _built(compiler, f"flexcosim_core_{digest}.so")
    library = ctypes.PyDLL(str(target))  # keeps the GIL: pythonfmu FMUs run Python inside
    library.fc_run.argtypes = [ctypes.POINTER(_Plan), ctypes.c_longlong, ctypes.c_longlong,
                               ctypes.c_void_p, ctypes.POINTER(_Outcome)]
    library.fc_run.restype = ctypes.c_int
    library.fc_format_csv.argtypes = [ctypes.c_void_p, ctypes.c_longlong, ctypes.c_size_t,
                                      ctypes.c_void_p]
    library.fc_format_csv.restype = ctypes.c_size_t
    library.fc_struct_sizes.argtypes = [ctypes.c_void_p]
    library.fc_struct_sizes.restype = None
    _check_layout(library, target)
    return library


def _built(compiler: str, name: str) -> Path:
    """The core ``name`` in the cache folder, built there if absent; a cache folder that
    cannot be written falls back to the user's private temporary one (flexcosim.cache)."""
    target = cache_dir() / name
    try:
        if not target.exists():
            _build(compiler, target)
        return target
    except OSError as error:
        try:
            target = fallback_root() / "core" / name
            if not target.exists():
                _build(compiler, target)
            return target
        except OSError:
            raise CoreUnavailableError(
                f"the compiled core cannot be written in {cache_dir()} nor in a temporary folder "
                f"({error.strerror or error}); set FLEXCOSIM_CACHE_DIR to a writable folder"
            ) from None


#: the structures of core.c and their ctypes mirrors, in the order fc_struct_sizes reports them
MIRRORED = {"fc_instance": _Instance, "fc_op": _Op, "fc_exchange": _Exchange, "fc_plan": _Plan,
            "fc_outcome": _Outcome, "fc_extrapolator": _Extrapolator}


def _check_layout(library: ctypes.PyDLL, target: Path) -> None:
    """CoreUnavailableError in one line if a ctypes structure here and its C structure differ
    in size (an edit of one side without the other)."""
    sizes = (ctypes.c_size_t * len(MIRRORED))()
    library.fc_struct_sizes(sizes)
    wrong = [f"{name} {size} bytes in C, {ctypes.sizeof(mirror)} in core.py"
             for (name, mirror), size in zip(MIRRORED.items(), sizes)
             if size != ctypes.sizeof(mirror)]
    if wrong:
        raise CoreUnavailableError(f"the compiled core {target.name} does not match "
                                   f"flexcosim/master/compiled_core.py: {'; '.join(wrong)}")


def _build(compiler: str, target: Path) -> None:
    """Compile the sources (and the generated Ryu tables) into ``target``, atomically."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        built = Path(tmp) / target.name
        Path(tmp, "csv_format_tables.h").write_text(ryu_tables())
        import subprocess  # only to build: a cached core starts without it

        done = subprocess.run([compiler, *FLAGS, f"-I{fmi_headers()}", f"-I{tmp}",
                               *map(str, SOURCES), "-o", str(built)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["no message"])[0]
            raise CoreUnavailableError(f"the compiled core did not build: {first}")
        os.replace(built, target)


def format_csv_rows(rows: memoryview, n_rows: int, width: int) -> bytes:
    """``n_rows`` rows of ``width`` C doubles as CSV lines, each value as ``repr`` writes it
    (csv_format.c); raises CoreUnavailableError without a C compiler. The one text buffer is
    held by one run at a time (runs on several threads write CSV files at once)."""
    library = _library()
    room = n_rows * (CSV_ROOM * width + 1)
    with _TEXT_LOCK:
        text = _text_buffer(room)
        source = (ctypes.c_char * len(rows)).from_buffer(rows) if len(rows) else None
        n = library.fc_format_csv(ctypes.addressof(source) if source is not None else None,
                                  n_rows, width, text)
        return ctypes.string_at(text, n)


_TEXT_LOCK = threading.Lock()
CSV_ROOM = 25  # characters a value takes at most, with its separator ("-2.2250738585072014e-308,")



@lru_cache(maxsize=1)
def _buffer(size: int) -> ctypes.Array:
    return ctypes.create_string_buffer(size)


def _text_buffer(room: int) -> ctypes.Array:
    """One text buffer for the CSV blocks, reused (grown to the next power of two)."""
    return _buffer(1 << max(16, (room - 1).bit_length()))


def available() -> bool:
    """Whether the compiled core can be used here (it is built on the first call)."""
    try:
        _library()
    except CoreUnavailableError:
        return False
    return True


def unavailable_reason() -> str:
    try:
        _library()
    except CoreUnavailableError as why:
        return str(why)
    return ""


def _address(array: object, index: int = 0) -> int:
    return ctypes.addressof(array) + index * ctypes.sizeof(ctypes.c_double)


class CompiledLoop:
    """The stepping loop in C for one wiring and schedule (instances already initialised)."""

    def __init__(self, instances: list[FmuInstance], multiples: list[int], schedule: Schedule,
                 plan: Sequence[tuple[object, int, FmuInstance]], sample_every: int,
                 extrapolators: dict[int, Extrapolator] | None = None) -> None:
        self.library = _library()
        extrapolators = extrapolators or {}
        self.instances = instances
        self.record_plan = plan
        position = {id(instance): i for i, instance in enumerate(instances)}
        self._keep: list[object] = []
        self._instances = (_Instance * len(instances))(*[
            _Instance(i.component_address, i.function_address("fmi2DoStep"),
                      i.function_address("fmi2GetReal"), i.function_address("fmi2SetReal"),
                      ctypes.addressof(i.input_refs), i.n_inputs, ctypes.addressof(i.input_values),
                      ctypes.addressof(i.output_refs), i.n_outputs,
                      ctypes.addressof(i.output_values), m, i.time,
                      self._extrapolator(extrapolators.get(id(i))))
            for i, m in zip(instances, multiples)])
        stepping, starts = [], [0]
        for pattern in schedule.due:
            stepping += [i for i, due in enumerate(pattern) if due]
            starts.append(len(stepping))
        self._stepping = (ctypes.c_int * max(1, len(stepping)))(*stepping)
        self._starts = (ctypes.c_size_t * len(starts))(*starts)
        self._after = (_Exchange * len(schedule.after))(
            *[self._exchange(x, position) for x in schedule.after])
        self._final = self._exchange(schedule.final, position)
        self._columns = (ctypes.c_void_p * max(1, len(plan)))(
            *[_address(array, index) for array, index, _ in plan])
        self.width = len(plan) + 1
        self.sample_every = sample_every
        self._rates = (ctypes.c_longlong * max(1, len(schedule.rates)))(
            *[multiple for _, multiple in schedule.rates])
        self._plan = _Plan(self._instances, len(schedule.rates), self._rates,
                           self._stepping, self._starts,
                           self._after, ctypes.pointer(self._final), self._columns, len(plan),
                           0.0, 0.0, 0.0, 0, sample_every)

    def _extrapolator(self, python: Extrapolator | None):
        """The C twin of an instance's Extrapolator (None: held inputs), holding the points
        the Python one has recorded so far (the initial exchange runs in Python)."""
        if python is None:
            return None
        n = python.instance.n_inputs
        values = (ctypes.c_double * (3 * max(1, n)))()
        scratch = (ctypes.c_double * max(1, n))()
        points = list(reversed(python.history))  # newest first
        for p, (_, raw) in enumerate(points):
            values[p * n:(p + 1) * n] = raw
        times = (ctypes.c_double * 3)(*[t for t, _ in points])
        twin = _Extrapolator(python.order, len(points), python.step, python.stop, times,
                             ctypes.addressof(values), ctypes.addressof(scratch))
        self._keep += [values, scratch, twin]
        return ctypes.pointer(twin)

    def _exchange(self, exchange: CompiledExchange, position: dict[int, int]) -> _Exchange:
        ops = (_Op * max(1, len(exchange.ops)))()
        for slot, op in zip(ops, exchange.ops):
            slot.kind = KIND[op.kind]
            if op.instance is not None:
                slot.instance = position[id(op.instance)]
            if op.kind == "get":
                slot.refs, slot.n = ctypes.addressof(op.refs), len(op.refs)
                slot.values = ctypes.addressof(op.values)
            elif op.kind == "move":
                slot.values, slot.index = ctypes.addressof(op.values), op.index
                slot.target, slot.target_index = ctypes.addressof(op.target), op.target_index
        reread = (ctypes.c_int * max(1, len(exchange.reread)))(
            *[position[id(i)] for i in exchange.reread])
        self._keep += [ops, reread]
        return _Exchange(ops, len(exchange.ops), reread, len(exchange.reread))

    def run(self, grid: TimeGrid, recorder: Recorder, done: LoopState,
            progress: Callable[[float], None] | None = None, stop: StopRequest | None = None,
            chunk: int | None = None) -> None:
        """Step over the grid in chunks (default: 1 % of the run, at most 1000 steps)."""
        plan = self._plan
        plan.t0, plan.h, plan.t_stop, plan.n_points = grid.start, grid.step, grid.stop, grid.n_steps
        n = grid.n_steps
        chunk = chunk or max(1, min(1000, n // 100))
        rows = (ctypes.c_double * (chunk * self.width))()
        raw = memoryview(rows).cast("B")
        outcome = _Outcome()
        stop = stop or StopRequest()
        k = 0
        try:
            while k < n:
                k_end = min(n, k + chunk)
                failed = self.library.fc_run(ctypes.byref(plan), k, k_end, ctypes.addressof(rows),
                                             ctypes.byref(outcome))
                recorder.append_rows(raw[:outcome.rows * self.width * 8], outcome.rows)
                k = outcome.steps_done
                if failed:
                    self._raise(outcome)
                if progress is not None:
                    progress(k / n)
                if stop.signal is not None and k < n:
                    raise RunInterruptedError(grid.stop if k == n else grid.start + k * grid.step,
                                              stop.signal)
        finally:
            for instance, state in zip(self.instances, self._instances):
                instance.time = state.time
            done.steps_done, done.time = k, (grid.stop if k == n else grid.start + k * grid.step)

    def _raise(self, outcome: _Outcome) -> None:
        if outcome.call == OUTPUT_CHECK:
            array, index, instance = self.record_plan[outcome.instance]
            raise CosimError(instance.name, "output check", outcome.time,
                             f"{instance.output_names[index]} = {array[index]} is not finite")
        instance = self.instances[outcome.instance]
        instance.check(CALLS[outcome.call], outcome.status, outcome.time)
