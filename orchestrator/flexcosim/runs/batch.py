"""Batches of runs: execute the specs a store lacks and collect their records.

:func:`execute` runs them on an flexcosim.runs.executor.Executor, storing each as it ends
(flexcosim.runs.store), and returns a :class:`Batch` of records by key; an interruption
(:func:`interruptible`, :class:`Interrupted`, flexcosim.runs.interruption) stops the workers
and keeps the finished runs stored.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from flexcosim.runs.executor import LocalExecutor, TaskFailure
from flexcosim.runs.interruption import Interrupted, interruptible  # noqa: F401 (public API)
from flexcosim.runs.run import RunOutcome, RunRecord, RunSpec, execute_run, new_record
from flexcosim.runs.setup import SetupError
from flexcosim.runs.store import RunStore, hold_store, release_store


@dataclass
class Batch:
    """What :func:`execute` did: records by key, and how many ran now or came from the store."""

    records: dict[str, RunRecord]
    executed: int
    reused: int


class BatchFailedError(RuntimeError):
    """Every run of a batch failed before it could step (at set-up or in its worker): there
    is no result to analyse, and none is returned as if there were (one line)."""


#: the failures of a run that never stepped: no verdict about the system, only about the set-up
NOT_RUN = ("setup", "worker")


def never_stepped(record: RunRecord) -> bool:
    """A run that failed before recording a row: at set-up, in its worker, or an FMU error
    at initialisation (t_end is NaN, stored as null, when nothing was recorded)."""
    t_end = record.get("t_end")
    return record.get("failure") in NOT_RUN or (
        not record.get("completed") and not (isinstance(t_end, float) and math.isfinite(t_end)))


def check_some_ran(records: Iterable[RunRecord], folder: Path | None = None) -> None:
    """Raise BatchFailedError when every record is of a run that never stepped; its message
    is the first run's, with where the records are kept (a diverged run is a result)."""
    records = list(records)
    if not records or not all(never_stepped(r) for r in records):
        return
    kept = f"; the records are in {Path(folder) / 'runs.jsonl'}" if folder is not None else ""
    first = records[0]
    raise BatchFailedError(f"every one of the {len(records)} runs failed before stepping "
                           f"({first.get('failure')}): {first.get('message') or 'no message'}"
                           f"{kept}")


def _worker_failure(spec: RunSpec, message: str) -> RunOutcome:
    record = new_record(spec)
    record.update(failure="worker", message=message)
    return {"record": record, "signals": {}}


def _shared_archive(specs: list[RunSpec]) -> bytes:
    """The bytes of the one .ssp archive a remote executor ships to its workers."""
    archives = {s.ssp for s in specs}
    path = Path(next(iter(archives)))
    if len(archives) != 1 or path.is_dir() or path.suffix.lower() == ".ssd":
        raise SetupError("a Dask study ships the system to the workers: give one .ssp archive")
    return path.read_bytes()


def execute_stored(specs: Iterable[RunSpec], out: Path | None, kind: str, executor=None,
                   workers: int | None = None,
                   progress: Callable[[float], None] | None = None, keep_signals: bool = True,
                   on_record: Callable[[RunSpec, RunRecord], None] | None = None
                   ) -> tuple[RunStore, Batch]:
    """A study's or sweep's runs: its store under ``out`` (of ``kind``), the runs it lacks
    executed (:func:`execute`), and :class:`BatchFailedError` when none of them stepped."""
    store = RunStore(out, kind=kind)
    batch = execute(specs, store, executor=executor, workers=workers, progress=progress,
                    keep_signals=keep_signals, on_record=on_record)
    check_some_ran(batch.records.values(), store.folder)
    return store, batch


def execute(specs: Iterable[RunSpec], store: RunStore, executor=None, workers: int | None = None,
            progress: Callable[[float], None] | None = None, keep_signals: bool = True,
            on_record: Callable[[RunSpec, RunRecord], None] | None = None,
            task: Callable[[RunSpec, bytes | None], RunOutcome] | None = None) -> Batch:
    """Run the specs the store lacks (longest first), storing each as it ends.

    ``executor``: an flexcosim.runs.executor.Executor; by default a local pool of ``workers``
    processes is started for the missing runs and closed afterwards. ``progress`` is called
    with the done fraction of the estimated cost; ``on_record`` with each new run's spec and
    record. ``keep_signals=False`` stores records only. On an interruption (any exception,
    :class:`Interrupted` included) the executor's workers are stopped at once; every run
    stored so far stays, and the next call with the same store runs only the rest. ``task``:
    the function that runs one spec in a worker (default :func:`execute_run`; an importable
    module-level function returning ``{"record": ..., "signals": ...}``, e.g. a robustness
    map's).
    """

    unique: dict[str, RunSpec] = {}
    for spec in specs:
        unique.setdefault(spec.key, spec)
    records = {}
    missing = []
    for key, spec in unique.items():
        stored = store.get(key)
        if stored is not None:
            records[key] = stored
        else:
            missing.append(spec)
    reused = len(records)
    missing.sort(key=lambda s: -s.cost)
    total = sum(s.cost for s in unique.values()) or 1.0
    done = sum(unique[k].cost for k in records)
    if progress is not None:
        progress(done / total)
    if missing:
        lock = hold_store(store.folder)
        own = executor is None
        if own:
            executor = LocalExecutor(min(workers or os.cpu_count() or 1, len(missing)))
        try:
            shared = _shared_archive(missing) if executor.ships_shared else None
            for index, outcome in executor.map(task or execute_run, missing, shared):
                spec = missing[index]
                if isinstance(outcome, TaskFailure):
                    outcome = _worker_failure(spec, outcome.message)
                record = outcome["record"]
                record["spec"] = spec.identity()
                store.save(record, outcome["signals"] if keep_signals else None)
                records[spec.key] = record
                done += spec.cost
                if on_record is not None:
                    on_record(spec, record)
                if progress is not None:
                    progress(done / total)
        except BaseException:
            executor.abort()
            raise
        finally:
            release_store(lock)
            if own:
                executor.close()
    _check_not_all_died([records[spec.key] for spec in missing])
    return Batch(records, executed=len(missing), reused=reused)


class WorkersDiedError(RuntimeError):
    """Every run executed died in its worker: nothing was computed (no result to return)."""


def _check_not_all_died(executed: list[RunRecord]) -> None:
    """Refuse a batch whose every new run failed in its worker (a task that raised there or a
    worker that died), in one line with the first reason: never a result of only failures.
    The records stay in the store and the next call runs them again."""
    if executed and all(record.get("failure") == "worker" for record in executed):
        first = executed[0].get("message") or "no message"
        raise WorkersDiedError(f"all {len(executed)} runs failed in their worker processes, "
                               f"nothing was computed (the first: {first})")


