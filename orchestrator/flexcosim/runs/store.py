"""The store of finished runs: runs.jsonl and runs/<key>.npz, resumable, one writer at a time."""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from flexcosim.analysis.metrics import METRIC_UNITS
from flexcosim.files import atomic_file, write_atomically
from flexcosim.messages import one_line
from flexcosim.runs.records import RunRecord
from flexcosim.runs.setup import SetupError

#: Bump when the meaning of a stored run changes, so that old runs.jsonl lines are not reused.
STORE_VERSION = 1


# -- the store of finished runs -----------------------------------------------------------------
def jsonable(value: Any) -> Any:
    """NaN and infinities as None (strict JSON), numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def nan_if_none(value: Any) -> Any:
    return math.nan if value is None else value


def metric_columns(record: RunRecord, measures: tuple[str, ...] = ()) -> dict[str, Any]:
    """A run's control metrics (every METRIC_UNITS name) and the chosen ``measures`` as table
    columns, NaN where the run has none."""
    metrics = record.get("metrics") or {}
    found = record.get("measures") or {}
    return {**{name: nan_if_none(metrics.get(name)) for name in METRIC_UNITS},
            **{name: nan_if_none(found.get(name)) for name in measures}}


class RunStore:
    """Finished runs: ``runs.jsonl`` (one JSON line per run) and ``runs/<key>.npz`` (signals).

    A run's signals are written atomically and fsynced before its journal line is appended
    (and fsynced), so a line always means a complete run; a line cut short by a kill is
    ignored on loading. With ``folder=None`` the store lives in memory only. Runs are added
    to a folder by one process at a time (:func:`hold_store`, in :func:`execute`) and, given
    ``kind``, a folder holds the runs of one kind of batch (:func:`claim_store_kind`).
    """

    def __init__(self, folder: Path | None,
                 notice: Callable[[str], None] | None = None, kind: str | None = None) -> None:
        self.folder = Path(folder) if folder is not None else None
        self.notice = notice or _print_notice
        self._records: dict[str, RunRecord] = {}
        self._signals: dict[str, dict[str, np.ndarray]] = {}
        self._open_line = False  # the journal ends in a line cut short: start a new one
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._load()
            if kind is not None:
                claim_store_kind(self.folder, kind, self._records.values())

    @property
    def journal(self) -> Path | None:
        return self.folder / "runs.jsonl" if self.folder is not None else None

    def _signal_path(self, key: str) -> Path:
        assert self.folder is not None
        return self.folder / "runs" / f"{key}.npz"

    def _load(self) -> None:
        if self.journal is None or not self.journal.is_file():
            return
        text = self.journal.read_text(encoding="utf-8", errors="replace")
        self._open_line = bool(text) and not text.endswith("\n")
        for line in text.splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a kill
            if not isinstance(record, dict) or "key" not in record:
                continue
            self._records[record["key"]] = record

    def get(self, key: str) -> RunRecord | None:
        """The stored record of a run, if it need not run again: not a worker's death, and its
        signals readable (a damaged or missing file is reported in one line, and the run is
        redone)."""
        record = self._records.get(key)
        if record is None or record.get("failure") == "worker":
            return None
        if record.get("has_signals") and self.folder is not None:
            problem = self._signal_problem(key)
            if problem is not None:
                self.notice(f"{self._signal_path(key)}: {problem}; its run is done again")
                del self._records[key]
                return None
        return record

    def _signal_problem(self, key: str) -> str | None:
        """Why the stored signals of ``key`` cannot be used, or None."""
        path = self._signal_path(key)
        if not path.is_file():
            return "missing"
        try:
            with np.load(path) as archive:
                for name in archive.files:
                    archive[name]
        except Exception as error:  # BadZipFile, EOFError, ValueError, OSError, ...
            return f"damaged ({one_line(error, with_type=True)})"
        return None

    def save(self, record: RunRecord, signals: dict[str, np.ndarray] | None) -> None:
        """Store a finished run: signals first (atomically, on disk), then its journal line."""
        record = dict(record)
        record["has_signals"] = bool(signals)
        key = record["key"]
        if self.folder is None:
            self._records[key] = record
            if signals:
                self._signals[key] = signals
            return
        if signals:
            with atomic_file(self._signal_path(key)) as stream:
                np.savez(stream, **{name.replace(".", "__"): v for name, v in signals.items()})
        line = json.dumps(jsonable(record), sort_keys=True) + "\n"
        if self._open_line:
            line = "\n" + line
            self._open_line = False
        with open(self.journal, "a", encoding="utf-8") as stream:
            stream.write(line)
            stream.flush()
            os.fsync(stream.fileno())
        self._records[key] = record

    def signals(self, key: str) -> dict[str, np.ndarray] | None:
        """The stored signals of a run (None if it has none)."""
        if key in self._signals:
            return self._signals[key]
        if self.folder is None:
            return None
        path = self._signal_path(key)
        if not path.is_file():
            return None
        with np.load(path) as archive:
            return {name.replace("__", "."): archive[name] for name in archive.files}


def hold_store(folder: Path | None) -> int | None:
    """Hold ``folder``'s store for this process while runs are added to it (a POSIX lock on
    ``.lock`` inside, until :func:`release_store` or the process dies, however it dies): two
    batches appending to one runs.jsonl at once would run the same runs twice. A SetupError
    if another process holds it; the descriptor to release otherwise (None: nothing held)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no POSIX locks on this system
        return None
    if folder is None:
        return None
    descriptor = os.open(Path(folder) / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.lockf(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(descriptor)
        raise SetupError(f"--out {folder}: another flexcosim is writing its runs there now; "
                         "wait for it to end or give another --out") from None
    return descriptor


def release_store(descriptor: int | None) -> None:
    """Let other processes add runs to the store again (:func:`hold_store`)."""
    if descriptor is not None:
        os.close(descriptor)


#: The file naming the kind of batch whose runs a store holds.
KIND_FILE = ".kind"


def _inferred_kind(records: Iterable[RunRecord]) -> str | None:
    """The kind of a store written before it named its kind, from its first record."""
    for record in records:
        if "bounded" not in record:
            return "robustness"
        return "study" if record.get("has_signals") else "sweep"
    return None


def claim_store_kind(folder: Path, kind: str, records: Iterable[RunRecord]) -> None:
    """Mark ``folder`` as holding the runs of a ``kind`` batch (study, sweep, robustness);
    a SetupError if it holds another kind's runs (their records are not of the same form)."""
    marker = Path(folder) / KIND_FILE
    held = marker.read_text().strip() if marker.is_file() else _inferred_kind(records)
    if held is not None and held != kind:
        raise SetupError(f"--out {folder}: holds the runs of a {held}, not of a {kind}; "
                         f"give the {kind} its own --out")
    if not marker.is_file():
        write_atomically(marker, f"{kind}\n".encode())


def _print_notice(line: str) -> None:
    print(line, file=sys.stderr)


def content_digest(path: Path, exclude: Path | None = None) -> str:
    """Content hash of an archive, or of every file of an unpacked SSP folder (an .ssd: of its
    folder). Files under ``exclude`` (the output folder of the study itself, when it lies
    inside the SSP folder) and hidden files are left out, so that what a study writes never
    changes its identity."""
    digest = hashlib.sha256()
    path = Path(path)
    if path.is_file() and path.suffix.lower() != ".ssd":
        files = [path]
        base = path.parent
    else:
        base = path if path.is_dir() else path.parent
        skip = Path(exclude).resolve() if exclude is not None else None
        files = sorted(p for p in base.rglob("*") if p.is_file()
                       and not any(part.startswith(".") for part in p.relative_to(base).parts)
                       and not (skip is not None and p.resolve().is_relative_to(skip)))
    for file in files:
        digest.update(str(file.relative_to(base)).encode("utf-8"))
        with open(file, "rb") as stream:
            for chunk in iter(lambda s=stream: s.read(1 << 20), b""):
                digest.update(chunk)
    return digest.hexdigest()
