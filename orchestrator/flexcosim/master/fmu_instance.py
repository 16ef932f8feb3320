"""One FMU instance behind a small, fast interface over the FMU's own FMI functions.

``FmuInstance`` is the master's view of one component: set-up by variable name
(``set_start_value``, ``prepare``), then a hot-path interface of pre-bound ctypes calls and
value arrays that the stepping loop uses without any lookup (``do_step_call`` with the
``step_start``/``step_length`` cells, ``get_outputs_call`` into ``output_values``,
``set_inputs_call`` from ``input_values``, ``check`` on a non-zero status). The calls go
straight to the FMU's functions, loaded with ctypes (flexcosim.master.fmu_binary) and described
by the cached model description (flexcosim.master.fmu_description), with no FMPy import.
FMI 3.0 co-simulation FMUs take the same path: what differs (function names, argument lists,
instantiation, the logger) is flexcosim.fmi_versions.

Any status other than fmi2OK raises ``CosimError`` naming the component, the FMI call, the
time and the FMU's own log messages (the instance logs and keeps the messages it receives),
and ends the run. What the master calls afterwards follows FMI 2.0 (section 2.1.3): after
fmi2Error only fmi2FreeInstance (no fmi2Terminate); after fmi2Fatal nothing at all, on no
instance of that FMU. pythonfmu's binary, as ``flexcosim build`` patches it
(flexcosim.packaging.pythonfmu_patch), reports a Python exception as fmi2Error and keeps the
instance's objects until fmi2FreeInstance, so freeing a failed instance is safe. The FMU's
binary is never unloaded (a pythonfmu binary unloaded from a Python process corrupts the
heap); see docs/cosimulation.md.
"""

from __future__ import annotations

import ctypes
import itertools
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

from flexcosim.cache import cache_folder, intact, sha256
from flexcosim.fmi_versions import (
    FMI3,
    FMI3_LOGGER,
    NO_INTERMEDIATE_UPDATE,
    calls_for,
    do_step_call,
    values_call,
)
from flexcosim.master.fmu_binary import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
    load_functions,
    logger_proxy,
)
from flexcosim.master.fmu_description import FmuDescription, cached_description
from flexcosim.system.model import Component

FMI_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal",
              5: "fmi2Pending"}


class CosimError(RuntimeError):
    """A failed FMI call or a bad value during a co-simulation, in one line."""

    def __init__(self, component: str, call: str, time: float | None, detail: str) -> None:
        where = f" at t = {time:.9g} s" if time is not None else ""
        super().__init__(f"{component}: {call} failed{where}: {detail}")
        self.component = component
        self.call = call
        self.time = time


_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]
_libc.free.restype = None


_EXTRACTED: dict[tuple[str, int, int], tuple[FmuDescription, str]] = {}  # this process's


# -- log messages ------------------------------------------------------------------------------
# An FMU's logger message is a printf format with variadic arguments (FMI 2.0, 2.1.5; the
# native FMUs pass "%s" and the line), which a ctypes callback cannot receive. FMPy's native
# proxy (fmpy.logging.addLoggerProxy) formats them and calls one Python logger, the same for the
# whole process: the last one installed. Every instance installs this dispatcher, which hands
# the text to the instance its componentEnvironment names, and anything else to FMPy's default
# printer (FMPy's own default callbacks go through the same proxy). docs/hosting.md#misuse-and-errors
_LOGS: dict[int, list] = {}  # componentEnvironment -> [raw messages, how many more to keep]
_environment_keys = itertools.count(1)


def _dispatch_log(environment: int | None, instance: bytes, status: int, category: bytes,
                  message: bytes) -> None:
    if environment in _LOGS:
        record = _LOGS[environment]
        if record[1] > 0:
            record[0].append(message)
            record[1] -= 1
    else:  # not one of ours: FMPy's default printer (FMPy loaded only then)
        from fmpy.fmi1 import printLogMessage

        printLogMessage(environment, instance, status, category, message)


_DISPATCH_LOG = fmi2CallbackLoggerTYPE(_dispatch_log)


def _dispatch_log3(environment: int | None, status: int, category: bytes, message: bytes) -> None:
    """The FMI 3.0 logger: its message is text (no varargs, no proxy needed)."""
    if environment in _LOGS:
        record = _LOGS[environment]
        if record[1] > 0:
            record[0].append(message)
            record[1] -= 1


_DISPATCH_LOG3 = FMI3_LOGGER(_dispatch_log3)

_add_logger_proxy = logger_proxy()  # None without the proxy library: messages unformatted


class FmuCache:
    """Model descriptions and extracted folders, shared by all instances of the same FMU.

    An FMU is extracted once into the cache folder (flexcosim.cache, ``fmu/``), in a folder
    named after its content hash and checked against its manifest at each use (a missing or
    edited file: extracted anew); a process keeps what it read (the model description)
    for its later runs, so the runs of a study's worker extract and parse each FMU once.
    Where the cache folder cannot be written, the FMU goes to a temporary folder removed by
    ``cleanup``.
    """

    def __init__(self) -> None:
        self._entries: dict[Path, tuple[FmuDescription, str]] = {}
        self._tmp_dirs: list[str] = []

    def get(self, fmu: Path) -> tuple[FmuDescription, str]:
        key = fmu.resolve()
        if key not in self._entries:
            if not key.exists():
                raise FileNotFoundError(f"FMU not found: {fmu}")
            status = key.stat()
            ident = (str(key), status.st_size, status.st_mtime_ns)
            entry = _EXTRACTED.get(ident)
            if entry is None or not intact(Path(entry[1])):
                entry = self._extract(key)
                if entry[1] not in self._tmp_dirs:
                    _EXTRACTED[ident] = entry
            self._entries[key] = entry
        return self._entries[key]

    def _extract(self, fmu: Path) -> tuple[FmuDescription, str]:
        digest = content_digest(fmu)
        try:
            folder = cached_extraction(fmu, digest)
        except OSError:  # no writable cache folder: a temporary one, as FMPy does
            # deferred: the extraction (and the SSP package, lxml) only without a cache folder
            from flexcosim.system.ssp.archive import extract_checked

            folder = Path(tempfile.mkdtemp(prefix="flexcosim_"))
            self._tmp_dirs.append(str(folder))
            extract_checked(fmu, folder, str(fmu), required="modelDescription.xml")
        return cached_description(folder, digest), str(folder)

    def cleanup(self) -> None:
        """Remove the temporary folders (the binaries stay mapped; unlinking is safe on POSIX);
        the cached extractions stay for the next run."""
        for folder in self._tmp_dirs:
            shutil.rmtree(folder, ignore_errors=True)
        self._tmp_dirs.clear()
        self._entries.clear()


def content_digest(fmu: Path) -> str:
    """The FMU's content hash, which names its cache entries."""
    return sha256(fmu.read_bytes()).hexdigest()[:16]


def cached_extraction(fmu: Path, digest: str | None = None) -> Path:
    """The folder of ``fmu`` extracted in the cache (extracted now if absent or not intact)."""
    target = cache_folder("fmu") / f"{fmu.stem}-{digest or content_digest(fmu)}"
    if intact(target):  # the common case, without importing the extraction (and lxml)
        return target
    # deferred: the extraction (and the SSP package, lxml) only when the cache lacks the FMU
    from flexcosim.system.ssp.archive import extract_into_cache

    return extract_into_cache(fmu, target, str(fmu), required="modelDescription.xml")


_PARKED: dict[tuple[str, str, str], list[tuple[int, fmi2CallbackFunctions, int]]] = {}
_REUSE = [False]


def reuse_instances(on: bool = True) -> None:
    """Batches (a study's, sweep's or map's worker): from now on, an instance whose run ended
    well is reset by fmi2Reset and kept instead of freed, and the next run of the same
    component of the same FMU in this process takes it instead of instantiating anew; the
    results are those of a fresh instance, to the bit (tests/master/test_instance_reuse.py)."""
    _REUSE[0] = on


_LOADED: dict[tuple[str, str], dict[str, object]] = {}  # this process's, by folder and model


def loaded_functions(md: FmuDescription, unzip_dir: str) -> dict[str, object]:
    """The FMI functions of an extracted FMU for one more instance (flexcosim.master.fmu_binary).
    The binary is loaded once per process and never unloaded; each instance gets its own
    copy of the table (a host may wrap calls), sharing the loaded functions."""
    key = (unzip_dir, md.coSimulation.modelIdentifier)
    if key not in _LOADED:
        _LOADED[key] = load_functions(unzip_dir, md.coSimulation.modelIdentifier, md.fmiVersion)
    return dict(_LOADED[key])


class FmuInstance:
    """One instantiated FMU of a system, addressed by variable names at set-up only.

    The hot-path interface (built by ``prepare``): ``input_values``/``output_values`` (ctypes
    double arrays in the order of ``input_names``/``output_names``), ``set_inputs_call``,
    ``get_outputs_call`` and ``do_step_call`` (no arguments, return the FMI status; the step
    call reads ``step_start`` and ``step_length``), ``check(call, status, time)`` and ``time``.
    """

    def __init__(self, component: Component, cache: FmuCache, max_log: int = 50) -> None:
        self.name = component.name
        self.component = component
        self.md, self.unzip_dir = cache.get(component.fmu)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.calls = calls_for(self.md)  # the FMI version's function names and call shapes
        self._raw_log: list[bytes | None] = []
        self.max_log = max_log
        try:
            self._functions = loaded_functions(self.md, self.unzip_dir)
        except OSError as error:
            raise CosimError(self.name, "loading the binary", None, str(error)) from None
        self._callbacks = self._make_callbacks()
        self.time = 0.0
        self.input_refs = (ctypes.c_uint * 0)()
        self.input_values = (ctypes.c_double * 0)()
        self.output_refs = (ctypes.c_uint * 0)()
        self.output_values = (ctypes.c_double * 0)()
        self.n_inputs = 0
        self.n_outputs = 0
        # the instance pointer as one ctypes object, shared by the pre-bound per-step calls
        self._instance = ctypes.c_void_p()
        self.failed = False  # the instance returned fmi2Error: only fmi2FreeInstance is left
        self.fatal = False   # it returned fmi2Fatal: call nothing on it (or its FMU) any more

    # -- logging ---------------------------------------------------------------------------
    def _make_callbacks(self) -> fmi2CallbackFunctions:
        """The FMU's callbacks: its log messages, formatted, go to ``log``."""
        key = next(_environment_keys)
        self._log_key = key
        _LOGS[key] = [self._raw_log, self.max_log]
        self._log_finalizer = weakref.finalize(self, _LOGS.pop, key, None)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _DISPATCH_LOG
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        callbacks.stepFinished = fmi2StepFinishedTYPE()
        callbacks.componentEnvironment = key
        if _add_logger_proxy is not None:
            _add_logger_proxy(ctypes.byref(callbacks))
        return callbacks

    @property
    def log(self) -> list[str]:
        """The FMU's log messages, formatted (up to ``max_log``)."""
        return [m.decode("utf-8", "replace") if m else "" for m in self._raw_log]

    def failure(self, call: str, status: int | None, time: float | None) -> CosimError:
        """The error for a failed call: status and the most telling log message."""
        messages = [m for m in self.log if m and "Fatal py exception" not in m
                    and m.strip() != "unknown error"]
        detail = messages[-1] if messages else "no message from the FMU"
        if status is not None:
            detail = f"{self.calls.status(status)}: {detail}"
        return CosimError(self.name, call, time, detail)

    def check(self, call: str, status: int, time: float | None = None) -> None:
        """Raise the CosimError of ``call`` unless ``status`` is fmi2OK (0)."""
        if status != 0:  # any status other than fmi2OK ends the run, fmi2Warning included
            self.failed = self.failed or status == 3
            self.fatal = self.fatal or status == 4
            raise self.failure(call, status, time)

    # -- life cycle --------------------------------------------------------------------------
    def instantiate(self, start_time: float, stop_time: float | None) -> None:
        if not self._adopt_parked():
            self._instantiate()
        self._instance.value = self.c
        self.stop_time = stop_time
        if self.calls is not FMI3:  # FMI 3.0: the experiment goes to EnterInitializationMode
            stop_defined = 1 if stop_time is not None else 0
            self.check("fmi2SetupExperiment", self._functions["fmi2SetupExperiment"](
                self.c, 0, 0.0, start_time, stop_defined, stop_time or 0.0), start_time)
        self.time = start_time

    def _instantiate(self) -> None:
        if self.calls is FMI3:
            self._instantiate_fmi3()
            return
        self.c = self._functions["fmi2Instantiate"](
            self.name.encode("utf-8"), 1, self.md.guid.encode("utf-8"),
            Path(self.unzip_dir, "resources").as_uri().encode("utf-8"),
            ctypes.byref(self._callbacks), 0, 1)
        if not self.c:
            raise self.failure("fmi2Instantiate", None, None)

    def _instantiate_fmi3(self) -> None:
        """fmi3InstantiateCoSimulation: no event mode, no early return, no intermediate
        update (the FMUs declare none), logging on, the logger of this module."""
        self.c = self._functions["fmi3InstantiateCoSimulation"](
            self.name.encode("utf-8"), self.md.guid.encode("utf-8"),
            str(Path(self.unzip_dir, "resources")).encode("utf-8") + b"/", False, True, False,
            False, None, 0, ctypes.c_void_p(self._log_key),
            ctypes.cast(_DISPATCH_LOG3, ctypes.c_void_p),
            ctypes.cast(NO_INTERMEDIATE_UPDATE, ctypes.c_void_p))
        if not self.c:
            raise self.failure("fmi3InstantiateCoSimulation", None, None)

    # -- reuse in batches (fmi2Reset) ------------------------------------------------------
    def _park_key(self) -> tuple[str, str, str]:
        return (self.unzip_dir, self.md.coSimulation.modelIdentifier, self.name)

    def _adopt_parked(self) -> bool:
        """Take over an instance of the same FMU and name that an earlier run of this process
        reset and parked (``reuse_instances``): its component, callbacks and log channel."""
        parked = _PARKED.get(self._park_key())
        if not parked:
            return False
        self.c, self._callbacks, key = parked.pop()
        self._log_finalizer.detach()
        _LOGS.pop(self._log_key, None)
        self._log_key = key
        _LOGS[key] = [self._raw_log, self.max_log]
        self._log_finalizer = weakref.finalize(self, _LOGS.pop, key, None)
        return True

    def _park(self) -> bool:
        """fmi2Reset a healthy instance and park it for the next run (``reuse_instances``);
        False where it cannot be (reuse off, a failed instance, no fmi2Reset, a refusal)."""
        reset = self.calls.name("Reset")
        if not _REUSE[0] or self.failed or self.fatal or reset not in self._functions:
            return False
        if self._functions[reset](self.c) != 0:
            return False
        self._log_finalizer.detach()
        _LOGS[self._log_key] = [[], 0]  # until adopted: nothing kept
        _PARKED.setdefault(self._park_key(), []).append((self.c, self._callbacks, self._log_key))
        return True

    def enter_initialization_mode(self) -> None:
        name = self.calls.name("EnterInitializationMode")
        if self.calls is FMI3:
            stop = self.stop_time
            status = self._functions[name](self.c, False, 0.0, self.time, stop is not None,
                                           stop or 0.0)
        else:
            status = self._functions[name](self.c)
        self.check(name, status, self.time)

    def exit_initialization_mode(self) -> None:
        name = self.calls.name("ExitInitializationMode")
        self.check(name, self._functions[name](self.c), self.time)

    def terminate(self) -> None:
        """fmi2Terminate and fmi2FreeInstance; after fmi2Error fmi2FreeInstance alone, after
        fmi2Fatal no call at all (FMI 2.0, section 2.1.3)."""
        if self.fatal:  # nothing more on any instance of this FMU, parked ones included
            for key in [k for k in _PARKED if k[0] == self.unzip_dir]:
                del _PARKED[key]
        if getattr(self, "c", None) and not self.fatal and not self._park():
            if not self.failed:
                self._functions[self.calls.name("Terminate")](self.c)
            self._functions[self.calls.name("FreeInstance")](self.c)
        self.c = None
        self._instance.value = None

    # -- values by name (set-up) -------------------------------------------------------------
    def variable(self, name: str):
        if name not in self.variables:
            raise CosimError(self.name, "variable lookup", None,
                             f"'{name}' is not a variable of {self.md.modelName}")
        return self.variables[name]

    def set_start_value(self, name: str, value: Any) -> None:
        """Set a parameter or start value by name, converted to the variable's type."""
        var = self.variable(name)
        vr = (ctypes.c_uint * 1)(var.valueReference)
        function, value_type = self.calls.setters.get(var.type, self.calls.setters["String"])
        call = f"{function} of {name}"
        if var.type == "Real":
            converted = float(value)
        elif var.type in ("Integer", "Enumeration"):
            if float(value) != int(float(value)):
                raise CosimError(self.name, call, None, f"{name} = {value} is not an integer")
            converted = int(float(value))
        elif var.type == "Boolean":
            flag = value if isinstance(value, bool) else str(value).lower() in ("1", "true")
            converted = int(flag)
        else:
            converted = str(value).encode("utf-8")
        status = values_call(self.calls, self._functions[function], self.c, vr, 1,
                             (value_type * 1)(converted))()
        self.check(call, status, self.time)

    # -- the fast path -----------------------------------------------------------------------
    def prepare(self, inputs: list[str], outputs: list[str]) -> None:
        """Build the value-reference and value arrays of the per-step calls once."""
        for name in inputs + outputs:
            if self.variable(name).type != "Real":
                raise CosimError(self.name, "connection", None,
                                 f"'{name}' is {self.variable(name).type}: only Real signals connect")
        self.input_names = list(inputs)
        self.output_names = list(outputs)
        self.n_inputs = len(inputs)
        self.n_outputs = len(outputs)
        self.input_refs = (ctypes.c_uint * self.n_inputs)(
            *[self.variables[n].valueReference for n in inputs])
        self.input_values = (ctypes.c_double * self.n_inputs)()
        self.output_refs = (ctypes.c_uint * self.n_outputs)(
            *[self.variables[n].valueReference for n in outputs])
        self.output_values = (ctypes.c_double * self.n_outputs)()
        self._get_real = self._raw(self.calls.name("GetReal"))
        self.set_inputs_call = values_call(self.calls, self._raw(self.calls.name("SetReal")),
                                           self._instance, self.input_refs, self.n_inputs,
                                           self.input_values)
        self.get_outputs_call = values_call(self.calls, self._get_real, self._instance,
                                            self.output_refs, self.n_outputs, self.output_values)
        self.step_start = ctypes.c_double()
        self.step_length = ctypes.c_double()
        self.do_step_call = do_step_call(self.calls, self._raw(self.calls.name("DoStep")),
                                         self._instance, self.step_start, self.step_length)

    def _raw(self, name: str):
        """The FMI function ``name`` as a bare ctypes prototype: the per-step calls pass
        ctypes objects built once (no argument conversion) and keep the GIL (PYFUNCTYPE), which
        pythonfmu's binary takes anyway; about 0.6 us less per call than FMPy's function."""
        return ctypes.PYFUNCTYPE(ctypes.c_int)(self.function_address(name))

    def set_inputs(self) -> None:
        """fmi2SetReal of every connected input from ``input_values``."""
        if self.n_inputs:
            status = self.set_inputs_call()
            if status:
                self.check(self.calls.name("SetReal"), status, self.time)

    def get_outputs(self) -> None:
        """fmi2GetReal of every needed output into ``output_values``."""
        if self.n_outputs:
            status = self.get_outputs_call()
            if status:
                self.check(self.calls.name("GetReal"), status, self.time)

    def make_subset_reader(self, names: list[str]):
        """(read, values, refs): a function doing one fmi2GetReal of ``names`` into
        ``values``, and the value references it reads."""
        refs = (ctypes.c_uint * len(names))(*[self.variable(n).valueReference for n in names])
        values = (ctypes.c_double * len(names))()
        call = values_call(self.calls, self._get_real, self._instance, refs, len(names), values)

        def read() -> None:
            status = call()
            if status:
                self.check(self.calls.name("GetReal"), status, self.time)

        return read, values, refs

    def function_address(self, name: str) -> int:
        """The address of the FMU's FMI function ``name`` (for the compiled stepping core)."""
        return ctypes.cast(self._functions[name], ctypes.c_void_p).value

    def raw_function(self, name: str):
        """The FMI function ``name`` as a bare ctypes prototype (``_raw``), to be called with
        ``handle`` first (flexcosim.master.input_derivatives)."""
        return self._raw(name)

    @property
    def handle(self) -> ctypes.c_void_p:
        """The instance's fmi2Component cell (its value is set at instantiation)."""
        return self._instance

    @property
    def component_address(self) -> int | None:
        """The fmi2Component of the instance (None before instantiation)."""
        return self._instance.value

    def do_step(self, time: float, step: float) -> None:
        self.step_start.value = time
        self.step_length.value = step
        status = self.do_step_call()
        if status:
            self.check(self.calls.name("DoStep"), status, time)
        self.time = time + step

    # -- FMU state (rollback of the adaptive macro step) ----------------------------------
    @property
    def can_get_and_set_state(self) -> bool:
        """Whether the FMU declares canGetAndSetFMUstate (what a rollback needs)."""
        return bool(self.md.coSimulation.canGetAndSetFMUstate)

    def get_state(self, state: ctypes.c_void_p | None = None) -> ctypes.c_void_p:
        """fmi2GetFMUstate into ``state`` (a new one if None; an old one is overwritten)."""
        state = state if state is not None else ctypes.c_void_p()
        name = self.calls.name("GetFMUstate")
        self.check(name, self._functions[name](self.c, ctypes.byref(state)), self.time)
        return state

    def set_state(self, state: ctypes.c_void_p) -> None:
        name = self.calls.name("SetFMUstate")
        self.check(name, self._functions[name](self.c, state), self.time)

    def free_state(self, state: ctypes.c_void_p) -> None:
        if state.value and getattr(self, "c", None) and not self.fatal:
            self._functions[self.calls.name("FreeFMUstate")](self.c, ctypes.byref(state))

    def serialized_state(self) -> bytes:
        """The FMU's current state serialised (fmi2SerializeFMUstate): to compare states."""
        state = self.get_state()
        try:
            size = ctypes.c_size_t()
            name = self.calls.name("SerializedFMUstateSize")
            self.check(name, self._functions[name](self.c, state, ctypes.byref(size)), self.time)
            buffer = (ctypes.c_char * size.value)()
            name = self.calls.name("SerializeFMUstate")
            self.check(name, self._functions[name](self.c, state, buffer, size), self.time)
            return bytes(buffer)
        finally:
            self.free_state(state)

    def get_real(self, names: list[str]) -> list[float]:
        """Values by name (set-up and diagnostics, not the hot path)."""
        refs = (ctypes.c_uint * len(names))(*[self.variable(n).valueReference for n in names])
        values = (ctypes.c_double * len(names))()
        name = self.calls.name("GetReal")
        self.check(name, values_call(self.calls, self._functions[name], self.c, refs, len(names),
                                     values)(), self.time)
        return list(values)
