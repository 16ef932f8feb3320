"""Where an SSP system is on disk: an .ssp archive (extracted once into a content-addressed
cache), an unpacked folder or an .ssd file, and how its relative URIs resolve.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit

from flexcosim.cache import MANIFEST, cache_folder, fallback_folder, fallback_root, intact
from flexcosim.system.ssp.xmltools import SSD_FILE_NAME, _raise


@dataclass(frozen=True)
class _Location:
    """Where the SSD is on disk and how files are named in messages."""

    ssd: Path                  # the SystemStructure.ssd (or other .ssd) on disk
    base: Path                 # the folder relative URIs are resolved against
    label: str                 # how the base folder is named in messages
    separator: str             # "!/" inside an archive, "/" on disk
    archive_root: Path | None  # extraction folder of an archive: sources must stay inside

    def name(self, path: Path) -> str:
        """The message name of a file under ``base`` (else its own path)."""
        try:
            relative = path.resolve().relative_to(self.base.resolve())
        except ValueError:
            return str(path)
        if self.label in ("", "."):
            return relative.as_posix()
        return f"{self.label}{self.separator}{relative.as_posix()}"


def default_cache_dir() -> Path:
    """Where archives are extracted: the ``ssp`` folder of the one cache folder
    (flexcosim.cache: $FLEXCOSIM_CACHE_DIR, else $XDG_CACHE_HOME/flexcosim, else
    ~/.cache/flexcosim)."""

    return cache_folder("ssp")


def _extract_archive(archive: Path, cache_dir: Path | None) -> Path:
    """Extract ``archive`` once into a folder named after its content hash; return the folder.

    Content addressing makes the extraction reusable across reads, runs and processes (a
    study's workers read the same archive), and a changed archive gets a new folder. The
    folder is filled under a temporary name and renamed into place, so concurrent readers
    never see a half-extracted archive.
    """
    where = str(archive)
    digest = hashlib.sha256()
    try:
        with archive.open("rb") as stream:
            for chunk in iter(lambda: stream.read(1 << 20), b""):
                digest.update(chunk)
    except OSError as error:
        _raise(where, None, f"cannot read the archive ({error.strerror or error})")
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    name = f"{archive.stem}-{digest.hexdigest()[:16]}"
    try:
        return extract_into_cache(archive, root / name, where)
    except OSError as error:  # a read-only $HOME or mount: the user's private temporary cache
        fallback = fallback_folder() / "ssp"
        try:
            return extract_into_cache(archive, fallback_root() / "ssp" / name, where)
        except OSError:
            _raise(where, None, f"cannot extract the archive: neither the cache folder {root} "
                   f"nor {fallback} can be written ({error.strerror or error}); set "
                   "FLEXCOSIM_CACHE_DIR to a writable folder")


def extract_into_cache(source: Path, target: Path, where: str,
                       required: str = SSD_FILE_NAME) -> Path:
    """``target``, the zip ``source`` extracted there unless it already is, intact: filled
    under a temporary name beside it and renamed into place (readers never see half)."""
    if intact(target):
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".extract-", dir=target.parent))
    try:
        extract_checked(source, staging, where, required=required)
        _replace_folder(staging, target)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return target


#: What an archive (or FMU) may expand to, in MiB, unless $FLEXCOSIM_MAX_EXTRACT_MB says more.
MAX_EXTRACT_MB = 2048
#: The largest expansion of one member above RATIO_FLOOR bytes (deflate reaches about 1000
#: on zeros; FMU binaries and XML stay far below).
MAX_RATIO = 200
RATIO_FLOOR = 1 << 20


def extract_checked(archive: Path, folder: Path, where: str, required: str = SSD_FILE_NAME
                    ) -> None:
    """Extract a zip into ``folder`` (no member outside it, no more than the limits allow:
    checked from its directory first, counted while writing) and write its manifest."""
    import zipfile  # only when extracting: a cached archive starts without it

    try:
        with zipfile.ZipFile(archive) as zf:
            members = zf.infolist()
            if required not in zf.namelist():
                _raise(where, None, f"no {required} at the root of the archive")
            for info in members:
                member = PurePosixPath(info.filename)
                if member.is_absolute() or ".." in member.parts or ":" in info.filename:
                    _raise(where, None, f"archive member '{info.filename}' points outside the "
                           "archive")
            for info in members:
                if _is_symlink(info):
                    _raise(where, None, f"archive member '{info.filename}' is a symbolic link; "
                                        "an SSP archive holds files and folders only")
            budget = _check_expansion(members, where)
            for info in members:
                budget -= _extract_member(zf, info, folder, budget, where)
    except zipfile.BadZipFile as error:
        _raise(where, None, f"not an SSP archive (zip): {error}")
    write_manifest(folder)


def _limit_bytes(where: str) -> int:
    text = os.environ.get("FLEXCOSIM_MAX_EXTRACT_MB", "")
    if not text:
        return MAX_EXTRACT_MB << 20
    try:
        megabytes = float(text)
    except ValueError:
        megabytes = float("nan")
    if not 0 < megabytes < float("inf"):
        _raise(where, None, f"FLEXCOSIM_MAX_EXTRACT_MB={text}: must be a number of MiB > 0")
    return int(megabytes * (1 << 20))


def _check_expansion(members: list, where: str) -> int:
    """The bytes the members may expand to, after refusing a zip bomb from the directory: a
    total above the limit, or a member above RATIO_FLOOR expanding more than MAX_RATIO times."""
    limit = _limit_bytes(where)
    total = sum(info.file_size for info in members)
    if total > limit:
        _raise(where, None, f"the archive expands to {total / (1 << 20):.1f} MiB, more than the "
               f"limit of {limit / (1 << 20):g} MiB (FLEXCOSIM_MAX_EXTRACT_MB raises it)")
    for info in members:
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * info.compress_size:
            _raise(where, None, f"archive member '{info.filename}' expands "
                   f"{info.file_size // max(info.compress_size, 1)} times ("
                   f"{info.file_size / (1 << 20):.1f} MiB from {info.compress_size} bytes), more "
                   f"than the limit of {MAX_RATIO} times for a member above 1 MiB")
    return limit


def _extract_member(zf: object, info: object, folder: Path, budget: int, where: str) -> int:
    """Write one member (the bytes counted: never more than its declared size, nor than the
    budget left); return the bytes written."""
    target = folder / info.filename
    if info.is_dir():
        try:
            target.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            _raise(where, None, f"cannot extract archive member '{info.filename}' "
                                f"({error.strerror or error})")
        return 0
    allowed, written = min(info.file_size, budget), 0
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(info) as source, target.open("wb") as sink:
            while chunk := source.read(1 << 20):
                written += len(chunk)
                if written > allowed:
                    _raise(where, None, f"archive member '{info.filename}' expands beyond "
                           f"{'its declared size' if allowed == info.file_size else 'the limit'}")
                sink.write(chunk)
    except OSError as error:  # a member under another that the archive holds as a file
        _raise(where, None, f"cannot extract archive member '{info.filename}' "
                            f"({error.strerror or error})")
    return written


def _is_symlink(info) -> bool:
    """Whether a zip member is a symbolic link (Unix mode bits in its external attributes)."""
    return info.create_system == 3 and stat.S_ISLNK(info.external_attr >> 16)


def write_manifest(folder: Path) -> None:
    """Record every extracted file's size and modification time (``intact`` compares them)."""
    entries = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            status = path.stat()
            entries[path.relative_to(folder).as_posix()] = [status.st_size, status.st_mtime_ns]
    (folder / MANIFEST).write_text(json.dumps(entries))


def _replace_folder(staging: Path, target: Path) -> None:
    """Rename ``staging`` to ``target``; a stale ``target`` is moved aside and removed first,
    a concurrent reader's intact one is kept."""
    try:
        staging.rename(target)
        return
    except OSError:
        if intact(target):
            return
    stale = Path(tempfile.mkdtemp(prefix=".stale-", dir=target.parent))
    try:
        target.rename(stale / target.name)
    except OSError:
        pass
    try:
        staging.rename(target)
    except OSError:
        if not intact(target):
            raise
    finally:
        shutil.rmtree(stale, ignore_errors=True)


def _locate(path: Path, cache_dir: Path | None) -> _Location:
    where = str(path)
    if path.is_dir():
        ssd = path / SSD_FILE_NAME
        if not ssd.is_file():
            _raise(where, None, f"folder has no {SSD_FILE_NAME}")
        return _Location(ssd, path, where.rstrip("/"), "/", None)
    if not path.exists():
        _raise(where, None, "no such file or folder")
    if path.suffix.lower() == ".ssd":
        return _Location(path, path.parent, str(path.parent), "/", None)
    folder = _extract_archive(path, cache_dir)
    return _Location(folder / SSD_FILE_NAME, folder, where, "!/", folder)


def _resolve_uri(uri: str, location: _Location, where: str, line: int | None, what: str) -> Path:
    """Resolve a component or parameter source URI relative to the SSD's folder."""
    parts = urlsplit(uri)
    if parts.fragment:
        _raise(where, line, f"{what}: source '{uri}' selects a fragment, which is not supported")
    if parts.scheme == "file":
        from urllib.request import url2pathname  # lazily: urllib.request costs 20-100 ms

        return Path(url2pathname(unquote(parts.path)))
    if parts.scheme or parts.netloc:
        _raise(where, line, f"{what}: source '{uri}' is not a relative or file: URI")
    resolved = (location.base / unquote(parts.path)).resolve()
    if location.archive_root is not None:
        try:
            resolved.relative_to(location.archive_root.resolve())
        except ValueError:
            _raise(where, line, f"{what}: source '{uri}' points outside the archive")
    return resolved

