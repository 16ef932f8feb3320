"""Files that are either complete or absent: the one atomic-write routine of flexcosim.

A file is written under a temporary name in its own folder, flushed and fsynced, given the
usual permissions (``mkstemp`` makes it 0600), renamed into place with ``os.replace``, and the
folder is fsynced so that the rename itself survives a crash. A reader therefore sees the old
file or the new one, never half of one; a journal that records a file after this returns can
trust it is on disk.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def fsync_folder(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` durable (no-op where folders cannot be opened)."""
    try:
        handle = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(handle)
    except OSError:
        pass
    finally:
        os.close(handle)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """A binary stream whose content replaces ``path`` when the block ends without an error.

    On an error (or an interruption) the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    fsync_folder(path.parent)


def write_atomically(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and durably (see the module doc); returns the path."""
    with atomic_file(path) as stream:
        stream.write(data)
    return Path(path)


def probe_writable(path: str | os.PathLike[str]) -> str | None:
    """Whether ``path`` can be written the way :func:`atomic_file` writes it, found by trying:
    the missing folders are created (and removed again), a sibling is created and removed,
    and an existing file is opened for appending (nothing is truncated). ``os.access`` is not
    asked: it says yes to root on read-only mounts and /proc. The reason in a few words, or
    None when it can be written."""
    path = Path(path)
    if path.is_dir():
        return "is a folder, give a file name"
    folder, missing = path.parent, []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    if not folder.is_dir():
        return f"cannot create a file in {folder} (not a folder)"
    created: list[Path] = []
    try:
        for step in reversed(missing):
            step.mkdir()
            created.append(step)
        handle, sibling = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe",
                                           dir=path.parent)
        os.close(handle)
        os.unlink(sibling)
    except OSError as error:
        return f"cannot create a file in {path.parent} ({error.strerror or error})"
    finally:
        for step in reversed(created):
            with contextlib.suppress(OSError):
                step.rmdir()
    if path.exists():
        try:
            with open(path, "ab"):
                pass
        except OSError as error:
            return f"the file exists and cannot be written ({error.strerror or error})"
    return None
