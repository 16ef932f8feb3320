"""The adaptive macro step on the compiled core: flexcosim/master/compiled_adaptive.c, built
like the fixed-step core (flexcosim.master.compiled_core) into the cache on first use.

``CompiledAdaptiveLoop`` steps an ``AdaptiveLoop`` (flexcosim.master.adaptive) in C when it
can (``supports``): the prediction estimate on held inputs (no extrapolation), every
component stepping every macro step, rollback, FMI 2.0, no replay; the same operations in the
same order as the Python loop, so the rows, the step log and the FMU states are the Python
loop's to the bit (tests/master/test_compiled_adaptive.py). Between chunks of accepted steps
it appends the rows to the recorder and the attempts to the step log, reports progress and
honours a stop request. docs/cosimulation.md#adaptive-macro-step.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

from flexcosim.c_toolchain import c_compiler, compiler_name, fmi_headers
from flexcosim.cache import sha256
from flexcosim.master import compiled_core as core
from flexcosim.master import step_control
from flexcosim.master.adaptive import MAX_FORCED, AdaptiveLoop, MinStepError
from flexcosim.master.fmu_instance import CosimError
from flexcosim.master.recorder import Recorder
from flexcosim.master.stepping import LoopState, RunInterruptedError, StopRequest

SOURCE = Path(__file__).with_name("compiled_adaptive.c")
CALLS = {**core.CALLS, 5: "fmi2GetFMUstate", 6: "fmi2SetFMUstate"}
MIN_STEP = 7
CHUNK = 1000  # accepted steps per call into C


class _AdaptivePlan(ctypes.Structure):
    _fields_ = [("plan", ctypes.POINTER(core._Plan)), ("n_instances", ctypes.c_size_t),
                ("get_state", ctypes.c_void_p), ("set_state", ctypes.c_void_p),
                ("states", ctypes.c_void_p), ("saved", ctypes.c_void_p),
                ("saved_times", ctypes.c_void_p), ("inputs", ctypes.c_void_p),
                ("n_inputs", ctypes.c_size_t), ("held", ctypes.c_void_p),
                *[(name, ctypes.c_double) for name in (
                    "rtol", "atol", "min_step", "max_step", "weight_step", "t_stop", "integrations",
                    "safety", "min_factor", "max_factor", "k")],
                ("max_forced", ctypes.c_longlong), ("t", ctypes.c_double), ("h", ctypes.c_double),
                ("err_prev", ctypes.c_double), ("has_prev", ctypes.c_int), ("grow", ctypes.c_int),
                ("forced_in_a_row", ctypes.c_longlong)]


class _AdaptiveOutcome(ctypes.Structure):
    _fields_ = [("core", core._Outcome), ("attempts", ctypes.c_longlong),
                ("do_steps", ctypes.c_longlong), ("rollbacks", ctypes.c_longlong),
                ("forced", ctypes.c_longlong), ("error", ctypes.c_double)]


@lru_cache(maxsize=1)
def _library() -> ctypes.PyDLL:
    """The compiled adaptive loop, built once per source version and compiler."""
    compiler = c_compiler()
    if compiler is None:
        raise core.CoreUnavailableError(f"no C compiler ('{compiler_name()}' not found)")
    source = SOURCE.read_bytes() + core.SOURCE.read_bytes()
    digest = sha256(source + " ".join((compiler, *core.FLAGS)).encode()).hexdigest()[:16]
    target = core.cache_dir() / f"flexcosim_adaptive_{digest}.so"
    if not target.exists():
        _build(compiler, target)
    library = ctypes.PyDLL(str(target))  # keeps the GIL, as the fixed-step core
    library.fa_run.argtypes = [ctypes.POINTER(_AdaptivePlan), ctypes.c_longlong,
                               ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p,
                               ctypes.POINTER(_AdaptiveOutcome)]
    library.fa_run.restype = ctypes.c_int
    sizes = (ctypes.c_size_t * 2)()
    library.fa_struct_sizes(sizes)
    if (sizes[0], sizes[1]) != (ctypes.sizeof(_AdaptivePlan), ctypes.sizeof(_AdaptiveOutcome)):
        raise core.CoreUnavailableError(f"{target.name} does not match compiled_adaptive.py")
    return library


def _build(compiler: str, target: Path) -> None:
    """Compile the source (it includes compiled_core.c) into ``target``, atomically."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        built = Path(tmp) / target.name
        import subprocess  # only to build

        done = subprocess.run([compiler, *core.FLAGS, f"-I{fmi_headers()}", f"-I{SOURCE.parent}",
                               str(SOURCE), "-o", str(built)], capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["no message"])[0]
            raise core.CoreUnavailableError(f"the compiled adaptive loop did not build: {first}")
        os.replace(built, target)


def available() -> bool:
    try:
        _library()
    except core.CoreUnavailableError:
        return False
    return True


def unsupported(loop: AdaptiveLoop) -> str:
    """Why the compiled loop cannot step ``loop`` ("" when it can)."""
    settings = loop.settings
    return ("the prediction estimate only" if settings.estimate != "prediction"
            else "no replay" if settings.replay is not None
            else "held inputs only (no --extrapolation)" if loop.extrapolators
            else "every component stepping every macro step" if any(loop.periods)
            else "rollback (canGetAndSetFMUstate in every FMU)" if not loop.rollback
            else "FMI 2.0 FMUs only" if any(i.calls.version != "2.0" for i in loop.instances)
            else "")


def _addresses(values: list[int]) -> ctypes.Array:
    return (ctypes.c_void_p * max(1, len(values)))(*values)


class CompiledAdaptiveLoop:
    """``loop`` (an AdaptiveLoop, wired and initialised) stepped in C."""

    def __init__(self, loop: AdaptiveLoop, schedule, record_plan) -> None:
        self.library = _library()
        self.loop = loop
        instances = loop.instances
        self.core = core.CompiledLoop(instances, [1] * len(instances), schedule, record_plan, 1)
        position = {id(i): k for k, i in enumerate(instances)}
        # the adaptive loop's own exchange of every component at a point
        final = self.core._exchange(loop._exchange(tuple([True] * len(instances))), position)
        self.core._keep.append(final)
        self.core._plan.final = ctypes.pointer(final)
        self.states = (ctypes.c_void_p * len(instances))()
        n_saved = sum(i.n_inputs + i.n_outputs for i in instances)
        self._keep = [
            _addresses([i.function_address("fmi2GetFMUstate") for i in instances]),
            _addresses([i.function_address("fmi2SetFMUstate") for i in instances]),
            (ctypes.c_double * max(1, n_saved))(), (ctypes.c_double * len(instances))(),
            _addresses([core._address(array, index) for array, index in loop.inputs]),
            (ctypes.c_double * max(1, len(loop.inputs)))()]
        get_state, set_state, saved, times, inputs, held = self._keep
        settings, pi = loop.settings, loop.controller
        self.plan = _AdaptivePlan(
            ctypes.pointer(self.core._plan), len(instances), ctypes.addressof(get_state),
            ctypes.addressof(set_state), ctypes.addressof(self.states), ctypes.addressof(saved),
            ctypes.addressof(times), ctypes.addressof(inputs), len(loop.inputs),
            ctypes.addressof(held), settings.rtol, settings.atol, settings.min_step,
            settings.max_step, loop.weight_step, 0.0, float(step_control.INTEGRATIONS), pi.safety,
            pi.min_factor, pi.max_factor, float(pi.k), MAX_FORCED, 0.0, 0.0, 0.0, 0, 1, 0)

    def run(self, t0: float, t_stop: float, recorder: Recorder, done: LoopState,
            progress: Callable[[float], None] | None = None,
            stop: StopRequest | None = None) -> None:
        """Step from t0 to t_stop, as AdaptiveLoop.run (rows to ``recorder``)."""
        plan, loop, log = self.plan, self.loop, self.loop.log
        loop.t0, loop.t_stop = t0, t_stop
        plan.t, plan.h, plan.t_stop = t0, loop.settings.initial_step, t_stop
        width = self.core.width
        rows = (ctypes.c_double * (CHUNK * width))()
        raw = memoryview(rows).cast("B")
        attempts = (ctypes.c_double * (4 * 4 * CHUNK))()
        outcome = _AdaptiveOutcome()
        stop = stop or StopRequest()
        try:
            while plan.t < t_stop:
                failed = self.library.fa_run(ctypes.byref(plan), CHUNK, 4 * CHUNK,
                                             ctypes.addressof(rows), ctypes.addressof(attempts),
                                             ctypes.byref(outcome))
                self._log(attempts, outcome)
                recorder.append_rows(raw[:outcome.core.rows * width * 8], outcome.core.rows)
                done.steps_done, done.time = log.n_accepted, plan.t
                if failed:
                    self._raise(outcome)
                if progress is not None:
                    progress((plan.t - t0) / (t_stop - t0))
                if stop.signal is not None and plan.t < t_stop:
                    raise RunInterruptedError(plan.t, stop.signal)
        finally:
            for instance, state in zip(loop.instances, self.core._instances):
                instance.time = state.time
            for instance, state in zip(loop.instances, self.states):
                instance.free_state(ctypes.c_void_p(state))

    def _log(self, attempts: ctypes.Array, outcome: _AdaptiveOutcome) -> None:
        log = self.loop.log
        for j in range(outcome.attempts):
            start, end, error, ok = attempts[4 * j:4 * j + 4]
            log.add(start, end - start, error, bool(ok))
            if ok:
                log.points.append(end)
        log.do_steps, log.rollbacks, log.forced = (outcome.do_steps, outcome.rollbacks,
                                                   outcome.forced)

    def _raise(self, outcome: _AdaptiveOutcome) -> None:
        call = outcome.core.call
        if call == MIN_STEP:
            raise MinStepError(outcome.core.time, outcome.error, self.loop.settings.min_step)
        if call == core.OUTPUT_CHECK:
            self.core._raise(outcome.core)
        instance = self.loop.instances[outcome.core.instance]
        instance.check(CALLS[call], outcome.core.status, outcome.core.time)
        raise CosimError(instance.name, CALLS[call], outcome.core.time,
                         f"returned status {outcome.core.status}")
