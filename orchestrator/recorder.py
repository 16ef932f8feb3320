"""Sample chosen variables of a running system into a structured numpy array.

Columns are ``time`` then one per recorded variable named ``component.variable`` (FMPy's CSV
format: a quoted header, ``time`` first; docs/cosimulation.md). Rows are
appended to one growing buffer of C doubles (``array('d')``: amortised O(1), no Python
object per value); ``result()`` turns it into the structured array. If a run fails, the rows
recorded so far are what ``result()`` returns, so they can still be written.
"""

from __future__ import annotations

from array import array
from pathlib import Path

import numpy as np


class Recorder:
    """Rows of (time, values...), appended by ``record`` (a row observer of the master)."""

    def __init__(self, columns: list[str]) -> None:
        self.columns = list(columns)
        self.buffer = array("d")  # rows back to back, as C doubles: appending is cheap
        self.n_rows = 0

    def record(self, time: float, values: list[float]) -> None:
        """Append one row (the caller decides when: every interval, and at the stop time)."""
        buffer = self.buffer
        buffer.append(time)
        buffer.extend(values)
        self.n_rows += 1

    def append_rows(self, raw: memoryview, n_rows: int) -> None:
        """Append ``n_rows`` rows given as raw C doubles, time then values, row after row
        (what the compiled stepping core writes)."""
        self.buffer.frombytes(raw)
        self.n_rows += n_rows

    def result(self) -> np.ndarray:
        """The recorded rows as a structured array with fields time, component.variable..."""
        dtype = np.dtype([("time", np.float64)] + [(name, np.float64) for name in self.columns])
        rows = np.frombuffer(self.buffer, dtype=np.float64).reshape(self.n_rows,
                                                                     len(self.columns) + 1)
        out = np.empty(self.n_rows, dtype=dtype)
        for index, name in enumerate(dtype.names):
            out[name] = rows[:, index]
        return out


def write_csv(result: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV in FMPy's format (quoted header, full precision)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = result.dtype.names
    with open(path, "w") as handle:
        handle.write(",".join(f'"{name}"' for name in names) + "\n")
        columns = [result[name] for name in names]
        for i in range(len(result)):
            handle.write(",".join(repr(float(column[i])) for column in columns) + "\n")
    return path


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by ``write_csv`` (or by FMPy) back into a structured array."""
    with open(path) as handle:
        header = handle.readline().strip()
    names = [name.strip('"') for name in header.split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    out = np.empty(data.shape[0], dtype=[(name, np.float64) for name in names])
    for index, name in enumerate(names):
        out[name] = data[:, index]
    return out
