"""Result files written as a run goes: CSV, MAT (v4, the Dymola/OpenModelica layout) or NPZ,
chosen by the file's extension, with the same columns (``time`` then ``component.variable``).

A writer takes blocks of rows (C doubles, row after row, what the recorder buffers) and keeps
nothing else in memory. It writes a temporary sibling of the target and renames it into place
when the run ends, also when it ends early on an FMU error or a signal (the rows recorded up
to then); if writing itself fails (a full disk, a file-size limit) the temporary is removed,
an earlier file of that name is left as it was, and ``ResultWriteError`` names the file.
The CSV text is each value's ``repr`` (the shortest text that reads back to the same double),
formatted in C by the compiled core (flexcosim/master/csv_format.c) or, with the Python loop, by
Python, to the same bytes. Formats and layouts: docs/cosimulation.md, "Result files".
"""

from __future__ import annotations

import fcntl
import glob
import os
import struct
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from flexcosim.files import fsync_folder

if TYPE_CHECKING:
    import numpy as np

FORMATS = (".csv", ".mat", ".npz")


class ResultWriteError(OSError):
    """A result file that could not be written, in one line naming it."""


def result_format(path: Path) -> str:
    """The format of ``path`` by its extension (".csv", ".mat" or ".npz"), or ValueError."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"unknown result format '{Path(path).suffix or '(none)'}': the extension "
                         f"chooses it, one of {', '.join(FORMATS)}")
    return suffix


def python_csv_rows(rows: memoryview, n_rows: int, width: int) -> bytes:
    """CSV lines of ``n_rows`` rows of ``width`` doubles with ``repr`` (the Python writer)."""
    values = rows.cast("d").tolist() if len(rows) else []
    lines = [",".join(map(repr, values[i:i + width])) for i in range(0, n_rows * width, width)]
    return "".join(line + "\n" for line in lines).encode()


class _TemporarySibling:
    """A temporary file beside ``path``, renamed onto it by ``commit`` (flexcosim.files).

    The temporary ``.<name>.XXXXXXXX.part`` is locked (flock) while it is written; a run
    killed outright (SIGKILL, power loss) leaves it behind unlocked, and the next writer of
    the same ``path`` removes those before it starts (a live writer's stays: it is locked).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_parts(self.path)
        handle, name = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".part",
                                        dir=self.path.parent)
        fcntl.flock(handle, fcntl.LOCK_EX)  # mine while this process lives
        self.temporary = Path(name)
        self.stream = os.fdopen(handle, "w+b", buffering=1 << 20)

    def commit(self) -> None:

        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.temporary, 0o666 & ~umask)
        os.replace(self.temporary, self.path)
        fsync_folder(self.path.parent)

    def discard(self) -> None:
        try:
            self.stream.close()
        except OSError:
            pass
        self.temporary.unlink(missing_ok=True)


def remove_stale_parts(path: Path) -> list[Path]:
    """Remove the temporaries of earlier writers of ``path`` that died: ``.<name>.*.part``
    files that no live process holds locked. The removed paths."""
    removed = []
    for part in Path(path).parent.glob(f".{glob.escape(Path(path).name)}.*.part"):
        try:
            handle = os.open(part, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # a live writer's
        finally:
            os.close(handle)  # (closing also releases a lock just taken)
        try:
            part.unlink()
            removed.append(part)
        except OSError:
            pass
    return removed


class ResultWriter:
    """The common life of a result file: ``write_rows`` blocks, then ``close`` (or ``discard``).

    An OSError while writing or closing discards the temporary and raises ResultWriteError.
    """

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = Path(path)
        self.columns = ["time", *columns]
        self.width = len(self.columns)
        self.n_rows = 0
        self.closed = False
        self._file = self._guard(lambda: _TemporarySibling(self.path))
        self._guard(self._begin)

    def _guard(self, action: Callable[[], object]) -> object:
        try:
            return action()
        except OSError as error:
            if getattr(self, "_file", None) is not None:
                self._file.discard()
            self.closed = True
            before = "kept as it was" if self.path.exists() else "not written"
            raise ResultWriteError(f"{self.path}: cannot write the results "
                                   f"({error.strerror or error}); {self.path.name} {before}"
                                   ) from None

    def write_rows(self, rows: memoryview, n_rows: int) -> None:
        """Append ``n_rows`` rows given as raw C doubles (time, then the columns)."""
        if n_rows:
            self._guard(lambda: self._rows(rows, n_rows))
            self.n_rows += n_rows

    def close(self) -> Path:
        """Finish the file and rename it into place; the path."""
        if not self.closed:
            self._guard(self._finish)
            self._guard(self._file.commit)
            self.closed = True
        return self.path

    def discard(self) -> None:
        """Drop the temporary (the target is left as it was)."""
        if not self.closed:
            self._file.discard()
            self.closed = True

    def _begin(self) -> None:  # the header
        pass

    def _rows(self, rows: memoryview, n_rows: int) -> None:
        raise NotImplementedError

    def _finish(self) -> None:  # the trailer
        pass


class CsvWriter(ResultWriter):
    """FMPy's CSV: a quoted header, ``time`` first, one line a row, values as ``repr``."""

    def __init__(self, path: Path, columns: list[str],
                 format_rows: Callable[[memoryview, int, int], bytes] = python_csv_rows) -> None:
        self.format_rows = format_rows
        super().__init__(path, columns)

    def _begin(self) -> None:
        self._file.stream.write((",".join(f'"{name}"' for name in self.columns) + "\n").encode())

    def _rows(self, rows: memoryview, n_rows: int) -> None:
        self._file.stream.write(self.format_rows(rows, n_rows, self.width))


def _mat_header(kind: int, rows: int, columns: int, name: str) -> bytes:
    """A MAT v4 matrix header: type (little-endian; 0 double, 20 int32, 51 text), size, name."""
    return struct.pack("<5i", kind, rows, columns, 0, len(name) + 1) + name.encode() + b"\0"


def _mat_text(name: str, strings: list[str]) -> bytes:
    """A text matrix stored transposed (binTrans): one string a column, space-padded."""
    length = max(1, *map(len, strings))
    body = b"".join(text.ljust(length).encode("latin-1", "replace") for text in strings)
    return _mat_header(51, length, len(strings), name) + body


class MatWriter(ResultWriter):
    """MAT v4 in the layout Dymola and OpenModelica write (``Aclass`` = Atrajectory, 1.1,
    binTrans): ``name``, ``description``, ``dataInfo``, ``data_1`` (time at start and end)
    and ``data_2`` (one column a row: time then the values), read by DyMat, OMPython,
    scipy.io.loadmat. The number of rows and the end time are filled in at the end."""

    def _begin(self) -> None:
        stream = self._file.stream
        aclass = ["Atrajectory", "1.1", "", "binTrans"]
        stream.write(_mat_header(51, 4, 11, "Aclass")
                     + b"".join(bytes(text.ljust(11)[i], "ascii") for i in range(11)
                                for text in aclass))
        stream.write(_mat_text("name", self.columns))
        stream.write(_mat_text("description", ["Time in [s]" if c == "time" else ""
                                               for c in self.columns]))
        info = [0, 1, 0, -1] + [v for j in range(2, self.width + 1) for v in (2, j, 0, -1)]
        stream.write(_mat_header(20, 4, self.width, "dataInfo") + struct.pack(f"<{len(info)}i", *info))
        stream.write(_mat_header(0, 2, 1, "data_1"))
        self._data_1 = stream.tell()
        stream.write(struct.pack("<2d", 0.0, 0.0))
        self._data_2 = stream.tell()
        stream.write(_mat_header(0, self.width, 0, "data_2"))
        self._first = self._last = 0.0

    def _rows(self, rows: memoryview, n_rows: int) -> None:
        values = rows.cast("d")
        if self.n_rows == 0:
            self._first = values[0]
        self._last = values[(n_rows - 1) * self.width]
        self._file.stream.write(rows)

    def _finish(self) -> None:
        stream = self._file.stream
        stream.seek(self._data_1)
        stream.write(struct.pack("<2d", self._first, self._last))
        stream.seek(self._data_2 + 8)
        stream.write(struct.pack("<i", self.n_rows))
        stream.seek(0, os.SEEK_END)


class NpzWriter(ResultWriter):
    """numpy's .npz: one array a column, named as the CSV's columns (``np.load(f)["time"]``).
    Each column goes to its own temporary file as the run goes; ``close`` stores them in the
    zip one after the other (uncompressed, as ``np.savez``)."""

    def _begin(self) -> None:
        self._parts = [tempfile.TemporaryFile(dir=self.path.parent) for _ in self.columns]

    def _rows(self, rows: memoryview, n_rows: int) -> None:
        # deferred: numpy only for .npz and rows read back (a run into a CSV never loads it)
        import numpy as np

        block = np.frombuffer(rows, dtype=np.float64).reshape(n_rows, self.width)
        for index, part in enumerate(self._parts):
            part.write(np.ascontiguousarray(block[:, index]).tobytes())

    def _finish(self) -> None:
        import zipfile

        # deferred: numpy only for .npz and rows read back (a run into a CSV never loads it)
        import numpy as np

        with zipfile.ZipFile(self._file.stream, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, part in zip(self.columns, self._parts):
                with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array_header_1_0(member, {
                        "descr": "<f8", "fortran_order": False, "shape": (self.n_rows,)})
                    part.seek(0)
                    for chunk in iter(lambda p=part: p.read(1 << 20), b""):
                        member.write(chunk)
                part.close()

    def discard(self) -> None:
        for part in getattr(self, "_parts", []):
            part.close()
        super().discard()


WRITERS = {".csv": CsvWriter, ".mat": MatWriter, ".npz": NpzWriter}


def open_writer(path: Path, columns: list[str],
                format_rows: Callable[[memoryview, int, int], bytes] | None = None) -> ResultWriter:
    """The writer of ``path``'s format for ``columns`` (``time`` is added first);
    ``format_rows``: the CSV text formatter (the compiled core's, else Python's)."""
    kind = result_format(path)
    if kind == ".csv":
        return CsvWriter(path, columns, format_rows=format_rows) if format_rows else CsvWriter(path, columns)
    return WRITERS[kind](path, columns)


def read_result(path: Path):
    """A result file of any of the formats back as a structured array (time, columns...)."""
    # deferred: numpy only for .npz and rows read back (a run into a CSV never loads it)
    import numpy as np

    kind = result_format(path)
    if kind == ".csv":
        return read_csv(path)
    if kind == ".npz":
        with np.load(path) as archive:
            names = list(archive.files)
            columns = {name: archive[name] for name in names}
    else:
        from scipy.io import loadmat

        mat = loadmat(path, chars_as_strings=False)
        names = ["".join(chars).rstrip() for chars in mat["name"].T]
        data = mat["data_2"]
        columns = {name: data[index] for index, name in enumerate(names)}
    out = np.empty(len(columns[names[0]]), dtype=[(name, np.float64) for name in names])
    for name in names:
        out[name] = columns[name]
    return out


def write_csv(result: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV in FMPy's format (quoted header, full precision)."""
    return _write(result, CsvWriter(Path(path), list(result.dtype.names[1:])))


def _write(result: np.ndarray, writer) -> Path:
    # deferred: numpy only for .npz and rows read back (a run into a CSV never loads it)
    import numpy as np

    names = result.dtype.names
    rows = np.zeros((len(result), len(names)), dtype=np.float64)
    for index, name in enumerate(names):
        rows[:, index] = result[name]
    writer.write_rows(memoryview(rows).cast("B"), len(result))
    return writer.close()


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by ``write_csv`` (or by FMPy) back into a structured array."""
    # deferred: numpy only for .npz and rows read back (a run into a CSV never loads it)
    import numpy as np

    with open(path) as handle:
        header = handle.readline().strip()
    names = [name.strip('"') for name in header.split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    out = np.empty(data.shape[0], dtype=[(name, np.float64) for name in names])
    for index, name in enumerate(names):
        out[name] = data[:, index]
    return out
