"""Executors: run independent tasks in worker processes, on this machine or on a Dask cluster.

Studies and sweeps hand an executor a function and a list of tasks; the executor runs every
task in a worker process and yields ``(index, outcome)`` pairs as the tasks finish, in any
order. A task that raises, or whose worker dies, yields a :class:`TaskFailure` in place of its
outcome; the other tasks go on.

Why processes: the FMUs are pythonfmu FMUs, which run inside the one Python interpreter of the
process that loads them, so threads would take turns on one GIL. Each worker process runs one
task at a time; the parent process only submits, collects and stores.

- :class:`LocalExecutor` (the default): a ``concurrent.futures.ProcessPoolExecutor`` started
  with the ``spawn`` context (a forked child would inherit a parent's half-used pythonfmu
  interpreter state). Its workers never import the parent's ``__main__``: the task functions
  are module-level functions of flexcosim, so a plain script that calls ``flexcosim.study``
  without ``if __name__ == "__main__":`` is not run again in every worker (which is what
  ``spawn`` does by default, and every run would fail). Workers are reused across tasks
  unless ``max_tasks_per_worker`` says otherwise (1: a fresh process for every task). If a
  worker dies (a crash inside an FMU's binary), the unfinished tasks are run again one by
  one, each in a fresh process, so that the task that crashes is reported as failed and the
  others complete. The pool has at most one process per core this process may use and per
  task (``capped_from`` keeps a larger number asked for, for the caller to say so). A worker
  never outlives the process that started it, however that process dies (SIGKILL included):
  it asks the kernel for a parent-death signal and polls its parent's pid. Workers ignore
  SIGINT; the parent stops them (:meth:`Executor.abort`) when it is interrupted. The parent
  waits in short slices and looks at the interruption flag between them
  (flexcosim.runs.interruption), so a signal is never raised inside ``wait``.
- :class:`DaskExecutor`: the same work on a dask.distributed cluster, through
  ``dask.distributed.Client(address)``. The ``shared`` object given to :meth:`Executor.map`
  (for studies: the bytes of the .ssp archive, FMUs included) is scattered to every worker
  once and passed to each task, so the FMUs travel with the work and the workers need no
  shared file system (a worker writes the archive once per machine to
  ``$TMPDIR/flexcosim-shipped/<sha256>.ssp`` and extracts it into its SSP cache); they
  need flexcosim installed (the task function is imported by name).
  With ``ship_shared=False`` nothing is scattered and the tasks read the archive from the path
  they carry, which must then be valid on every worker (a shared file system). Workers
  started with several threads still run one task at a time per process (the task function
  holds a process-wide lock), so start them with ``--nthreads 1`` and more processes.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import multiprocessing.context
import multiprocessing.spawn
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from flexcosim.messages import one_line
from flexcosim.runs import interruption

#: ProcessPoolExecutor's max_tasks_per_child is Python 3.11's; on 3.10 a pool's workers live
#: as long as it does (the isolated pools of a crash's tasks serve one task each anyway)
WORKERS_RENEWABLE = sys.version_info >= (3, 11)

TaskFunction = Callable[[Any, Any], Any]


@dataclass
class TaskFailure:
    """A task that did not return: it raised in the worker, or its worker died."""

    message: str


_BROKEN = object()  # marks a future whose worker process died

#: How often a worker checks that its parent is still alive [s].
PARENT_POLL = 0.5

#: How often the Dask map looks for finished tasks (and at the interruption flag) [s].
DASK_POLL = 0.02

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _worker_started(parent: int) -> None:
    """Set up a local worker process: it never outlives ``parent``, however the parent dies
    (the kernel's parent-death signal where there is one, and a thread that polls the parent
    pid), and leaves SIGINT to the parent, which stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL)
        os._exit(1)

    threading.Thread(target=watch, name="flexcosim-parent-watch", daemon=True).start()


#: The name of every local worker process starts so: their start never imports __main__.
WORKER_NAME = "flexcosim-worker"
_install_lock = threading.Lock()


def _without_main(original: Callable[[str], dict]) -> Callable[[str], dict]:
    """``multiprocessing.spawn.get_preparation_data`` leaving the parent's ``__main__`` out
    of what a flexcosim worker is told to import first (other processes are untouched)."""

    def preparation(name: str) -> dict:
        data = original(name)
        if str(name).startswith(WORKER_NAME):
            data.pop("init_main_from_path", None)
            data.pop("init_main_from_name", None)
        return data

    preparation.flexcosim_without_main = True  # type: ignore[attr-defined]
    return preparation


def _spawn_without_main() -> None:
    """Install :func:`_without_main` once (idempotent, from any thread)."""
    with _install_lock:
        current = multiprocessing.spawn.get_preparation_data
        if not getattr(current, "flexcosim_without_main", False):
            multiprocessing.spawn.get_preparation_data = _without_main(current)


class _WorkerProcess(multiprocessing.context.SpawnProcess):
    """A spawned worker named ``flexcosim-worker-...``: started without the parent's __main__."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.name = f"{WORKER_NAME}-{self.name}"


class _WorkerContext(multiprocessing.context.SpawnContext):
    """The spawn context whose processes are :class:`_WorkerProcess`."""

    Process = _WorkerProcess


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it): more
    worker processes than that only take turns on them, each with its own FMUs loaded."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class Executor:
    """Runs ``function(task, shared)`` for every task in worker processes.

    ``workers``: how many tasks run at the same time. ``ships_shared``: whether the ``shared``
    object is sent to the workers (remote executors) or the tasks find what they need on the
    local file system (``shared`` is then passed as None).
    """

    workers: int = 1
    ships_shared: bool = False
    name: str = "executor"

    def map(self, function: TaskFunction, tasks: Sequence[Any],
            shared: Any = None) -> Iterator[tuple[int, Any]]:
        """Yield ``(index into tasks, outcome or TaskFailure)`` as each task finishes."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers (or the connection to the cluster)."""

    def abort(self) -> None:
        """Stop at once (an interruption): drop unfinished tasks; :meth:`close` follows."""
        self.close()

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class LocalExecutor(Executor):
    """A process pool on this machine (``spawn`` start method by default)."""

    name = "local"

    def __init__(self, workers: int | None = None, start_method: str = "spawn",
                 max_tasks_per_worker: int | None = None) -> None:
        if start_method == "fork":
            raise ValueError("the 'fork' start method is refused: pythonfmu FMUs must not be "
                             "forked mid-use (use 'spawn' or 'forkserver')")
        if max_tasks_per_worker is not None and not WORKERS_RENEWABLE:
            raise ValueError(f"max_tasks_per_worker={max_tasks_per_worker}: needs Python 3.11 or "
                             f"newer (this is {sys.version.split()[0]})")
        cores = available_cores()
        count = workers if workers is not None else cores
        if count < 1:
            raise ValueError(f"--workers {count}: need at least one worker")
        #: the number asked for, when it was more than the cores (the pool has one per core)
        self.capped_from = count if count > cores else None
        self.workers = min(count, cores)
        self.start_method = start_method
        self.max_tasks_per_worker = max_tasks_per_worker
        self._pool: ProcessPoolExecutor | None = None
        self._isolated: ProcessPoolExecutor | None = None

    def _new_pool(self, workers: int, isolated: bool = False) -> ProcessPoolExecutor:
        if self.start_method == "spawn":
            _spawn_without_main()
            context: Any = _WorkerContext()
        else:
            context = multiprocessing.get_context(self.start_method)
        kwargs: dict[str, Any] = {}
        per_worker = 1 if isolated else self.max_tasks_per_worker
        if per_worker is not None and WORKERS_RENEWABLE:
            kwargs["max_tasks_per_child"] = per_worker
        return ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                   initializer=_worker_started, initargs=(os.getpid(),), **kwargs)

    def map(self, function: TaskFunction, tasks: Sequence[Any],
            shared: Any = None) -> Iterator[tuple[int, Any]]:
        pending = list(range(len(tasks)))
        if pending:
            pending = yield from self._run_pooled(function, tasks, shared, pending)
        # After a crash the unfinished tasks run one by one, each in a fresh process, so that
        # the task that kills its worker is known and the others still run.
        for index in pending:
            pool = self._isolated = self._new_pool(workers=1, isolated=True)
            try:
                future = pool.submit(function, tasks[index], shared)
                while not wait([future], timeout=interruption.POLL_INTERVAL).done:
                    interruption.check()
                outcome = self._outcome(future)
            finally:
                self._isolated = None
                pool.shutdown(wait=True, cancel_futures=True)
            if outcome is _BROKEN:
                outcome = TaskFailure("the worker process died while running this task "
                                      "(a crash inside an FMU?)")
            yield index, outcome

    def _run_pooled(self, function: TaskFunction, tasks: Sequence[Any], shared: Any,
                    indices: list[int]):
        """Run ``indices`` on the pool; return the ones left unfinished by a crash."""
        if self._pool is None:  # no more processes than tasks either
            self._pool = self._new_pool(min(self.workers, len(indices)))
        futures = {self._pool.submit(function, tasks[i], shared): i for i in indices}
        unfinished: list[int] = []
        waiting = set(futures)
        while waiting:
            interruption.check()
            done, waiting = wait(waiting, timeout=interruption.POLL_INTERVAL,
                                 return_when=FIRST_COMPLETED)
            for future in done:
                outcome = self._outcome(future)
                if outcome is _BROKEN:
                    unfinished.append(futures[future])
                else:
                    yield futures[future], outcome
        if unfinished:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        return sorted(unfinished)

    @staticmethod
    def _outcome(future: Future) -> Any:
        try:
            return future.result()
        except BrokenProcessPool:
            return _BROKEN
        except BaseException as error:  # the task raised in the worker
            return TaskFailure(one_line(error, with_type=True))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def abort(self) -> None:
        """Kill the workers now (an interruption): their unfinished tasks are dropped."""
        for pool in (self._pool, self._isolated):
            if pool is None:
                continue
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.kill()
            pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._isolated = None


class DaskExecutor(Executor):
    """The same work on a dask.distributed cluster: ``Client(address)``.

    ``address``: a scheduler address (``tcp://host:8786``) or anything ``Client`` accepts (a
    ``LocalCluster``). ``ship_shared``: scatter the shared object (the .ssp archive's bytes) to
    every worker once (default) rather than let the tasks read it from a shared path.
    """

    name = "dask"

    def __init__(self, address: Any, ship_shared: bool = True, timeout: float = 10.0) -> None:
        try:
            from dask.distributed import Client
        except ImportError as error:  # pragma: no cover - dask is a declared extra
            raise RuntimeError("--scheduler needs dask.distributed: pip install "
                               "'flexcosim[dask]'") from error
        try:
            self.client = Client(address, timeout=timeout)
        except OSError as error:
            raise RuntimeError(f"cannot reach the Dask scheduler at {address}: "
                               f"{one_line(error, with_type=True)}") from error
        self.ships_shared = ship_shared
        self.address = address
        threads = self.client.nthreads()
        self.workers = max(1, len(threads))

    def map(self, function: TaskFunction, tasks: Sequence[Any],
            shared: Any = None) -> Iterator[tuple[int, Any]]:
        from dask.distributed import as_completed

        shared_ref = None
        if shared is not None and self.ships_shared:
            shared_ref = self.client.scatter(shared, broadcast=True, hash=True)
        futures = self._futures = {}
        for index, task in enumerate(tasks):
            future = self.client.submit(function, task, shared_ref, pure=False,
                                        key=f"flexcosim-run-{index}-{os.urandom(4).hex()}")
            futures[future] = index
        completed = as_completed(list(futures))
        while not completed.is_empty():
            interruption.check()
            batch = completed.next_batch(block=False)
            if not batch:
                time.sleep(DASK_POLL)
            for future in batch:
                index = futures.pop(future)
                try:
                    outcome = future.result()
                except BaseException as error:  # raised in the worker, or the worker was lost
                    outcome = TaskFailure(one_line(error, with_type=True))
                future.release()
                yield index, outcome

    def abort(self) -> None:
        """Cancel the tasks not finished yet, then close the connection."""
        pending = list(getattr(self, "_futures", {}))
        if pending:
            self.client.cancel(pending)
        self.close()

    def close(self) -> None:
        self.client.close()


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The local pool (``workers`` processes, default one per core), or a Dask client."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)
