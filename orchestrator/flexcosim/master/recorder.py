"""Sample chosen variables of a running system into a structured numpy array or a file.

Columns are ``time`` then one per recorded variable named ``component.variable`` (FMPy's CSV
format: a quoted header, ``time`` first; docs/cosimulation.md). Rows are
appended to one buffer of C doubles (``array('d')``: amortised O(1), no Python object per
value). Without a writer the buffer grows and ``result()`` turns it into the structured
array; with one (flexcosim.master.result_files: a CSV, MAT or NPZ file written as the run goes) the
buffer is handed to the writer every ``FLUSH_ROWS`` rows and emptied, so memory does not grow
with the run. If a run fails, the rows recorded so far are in ``result()`` or in the file.
"""

from __future__ import annotations

from array import array
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

FLUSH_ROWS = 4096  # rows handed to a writer at a time (about 0.7 MB for 21 columns)


class Recorder:
    """Rows of (time, values...), appended by ``record`` (a row observer of the master).

    ``writer``: an flexcosim.master.result_files writer that gets the rows in blocks (``flush``) instead
    of keeping them; ``n_rows`` counts every row recorded either way.
    """

    def __init__(self, columns: list[str], writer=None) -> None:
        self.columns = list(columns)
        self.buffer = array("d")  # rows back to back, as C doubles: appending is cheap
        self.n_rows = 0
        self.writer = writer
        self._held = 0  # rows in the buffer (with a writer: not yet handed over)

    def record(self, time: float, values: list[float]) -> None:
        """Append one row (the caller decides when: every interval, and at the stop time)."""
        buffer = self.buffer
        buffer.append(time)
        buffer.extend(values)
        self.n_rows += 1
        self._held += 1
        if self.writer is not None and self._held >= FLUSH_ROWS:
            self.flush()

    def append_rows(self, raw: memoryview, n_rows: int) -> None:
        """Append ``n_rows`` rows given as raw C doubles, time then values, row after row
        (what the compiled stepping core writes)."""
        self.buffer.frombytes(raw)
        self.n_rows += n_rows
        self._held += n_rows
        if self.writer is not None and self._held >= FLUSH_ROWS:
            self.flush()

    def flush(self) -> None:
        """Hand the buffered rows to the writer and empty the buffer (no-op without one)."""
        if self.writer is not None and self._held:
            self.writer.write_rows(memoryview(self.buffer).cast("B"), self._held)
            del self.buffer[:]
            self._held = 0

    def result(self) -> np.ndarray:
        """The recorded rows as a structured array with fields time, component.variable...
        (with a writer: the rows not yet handed to it, none after ``flush``)."""
        # deferred: numpy only for rows kept in memory (a run into a file never loads it)
        import numpy as np

        dtype = np.dtype([("time", np.float64)] + [(name, np.float64) for name in self.columns])
        rows = np.frombuffer(self.buffer, dtype=np.float64).reshape(self._held,
                                                                     len(self.columns) + 1)
        out = np.empty(self._held, dtype=dtype)
        for index, name in enumerate(dtype.names):
            out[name] = rows[:, index]
        return out
