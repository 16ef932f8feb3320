"""The one cache folder of flexcosim: extracted archives (``ssp/``), extracted FMUs
(``fmu/``), FMUs' model descriptions (``description/``), archives' systems as read
(``system/``) and the compiled core (``core/``), each named after its content so that processes
share them and a changed input gets a new entry.

``$FLEXCOSIM_CACHE_DIR`` names the folder, else ``$XDG_CACHE_HOME/flexcosim``, else
``~/.cache/flexcosim`` (docs/cosimulation.md, "Caches").
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

#: The file listing an extracted folder's files with their sizes and modification times.
MANIFEST = ".flexcosim-manifest.json"


def sha256(data: bytes = b""):
    """A SHA-256 hash object: CPython's own implementation where it has one (importing
    hashlib loads OpenSSL, about 15 ms of a 0.1 s start), else hashlib's; same digests."""
    return _sha256_implementation()(data)


@lru_cache(maxsize=1)
def _sha256_implementation():
    """Found once (a failed import is tried anew at every call otherwise: 1 ms)."""
    try:
        from _sha2 import sha256 as implementation  # CPython 3.12 and later
    except ImportError:
        try:
            from _sha256 import sha256 as implementation  # CPython 3.10, 3.11
        except ImportError:
            from hashlib import sha256 as implementation
    return implementation


def cache_root() -> Path:
    """The cache folder (not created here)."""
    explicit = os.environ.get("FLEXCOSIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexcosim"


def fallback_folder() -> Path:
    """The name of ``fallback_root`` (not created here): ``$TMPDIR/flexcosim-<uid>``."""
    return Path(tempfile.gettempdir()) / f"flexcosim-{os.getuid()}"


def fallback_root() -> Path:
    """Where a cache that cannot be written falls back to: a folder of this user only under
    the temporary folder (created with mode 0700; one of another owner or open to others is
    not used, OSError). Content-addressed as the cache, so runs and a study's workers share
    it (docs/cosimulation.md, "Caches")."""
    folder = fallback_folder()
    folder.mkdir(mode=0o700, exist_ok=True)
    status = folder.lstat()
    if not folder.is_dir() or folder.is_symlink() or status.st_uid != os.getuid() \
            or status.st_mode & 0o077:
        raise PermissionError(13, "Permission denied: not a private folder of this user",
                              str(folder))
    return folder


def cache_folder(kind: str) -> Path:
    """The cache subfolder of one kind of entry: "ssp", "fmu", "description", "system" or
    "core"."""
    return cache_root() / kind


def intact(folder: Path) -> bool:
    """Whether a cached extraction still holds what was extracted: every file of its manifest
    with the same size and modification time (a stat each: cheap). A folder without a
    manifest, with a missing or an edited file, is not; it is extracted anew."""
    try:
        entries = json.loads((folder / MANIFEST).read_text())
        for name, (size, mtime) in entries.items():
            status = (folder / name).stat()
            if status.st_size != size or status.st_mtime_ns != mtime:
                return False
    except (OSError, ValueError, TypeError):
        return False
    return True


#: The format of the JSON entries (``description/``, ``system/``): a header line with this
#: number and the SHA-256 of the payload line that follows. Format 2 was pickled (loading a
#: pickle runs code, and a damaged one could raise anything); an older entry is not read.
FORMAT = 3

#: What reading a damaged entry can raise, decoding included: the entry is then read anew.
DAMAGED = (OSError, ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError,
           MemoryError, OverflowError)


def load_entry(entry: Path, decode: Callable[[Any], T]) -> T | None:
    """``decode`` of the JSON value ``store_entry`` wrote in ``entry``; None if absent, of
    another format, damaged (its checksum, its JSON or ``decode`` fails): the caller reads
    anew and stores it again. JSON runs no code, whatever the file holds."""
    try:
        header, _, payload = entry.read_bytes().partition(b"\n")
        meta = json.loads(header)
        if meta.get("format") != FORMAT or meta.get("sha256") != sha256(payload).hexdigest():
            return None
        return decode(json.loads(payload))
    except DAMAGED:
        return None


def store_entry(entry: Path, value: Any) -> None:
    """Write the JSON ``value`` into ``entry`` atomically (readers never see half), under a
    header with the format and the payload's checksum; a cache folder that cannot be
    written is skipped (the next run reads anew)."""
    payload = json.dumps(value, separators=(",", ":")).encode()
    header = json.dumps({"format": FORMAT, "sha256": sha256(payload).hexdigest()}).encode()
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        handle, tmp = tempfile.mkstemp(prefix=".tmp-", dir=entry.parent)
        with os.fdopen(handle, "wb") as stream:
            stream.write(header + b"\n" + payload)
        os.replace(tmp, entry)
    except OSError:
        pass
