"""Where an SSP system is on disk: an .ssp archive (extracted once into a content-addressed
cache), an unpacked folder or an .ssd file, and how its relative URIs resolve.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit
from urllib.request import url2pathname

from orchestrator.ssp.xmltools import SSD_FILE_NAME, _raise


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
    """Where archives are extracted: $FLEXCOSIM_CACHE_DIR, else $XDG_CACHE_HOME/flexcosim/ssp,
    else ~/.cache/flexcosim/ssp."""
    explicit = os.environ.get("FLEXCOSIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexcosim" / "ssp"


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
    target = root / f"{archive.stem}-{digest.hexdigest()[:16]}"
    if (target / SSD_FILE_NAME).is_file():
        return target
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".extract-", dir=root))
    try:
        try:
            with zipfile.ZipFile(archive) as zf:
                names = zf.namelist()
                if SSD_FILE_NAME not in names:
                    _raise(where, None, f"no {SSD_FILE_NAME} at the root of the archive")
                for name in names:
                    member = PurePosixPath(name)
                    if member.is_absolute() or ".." in member.parts or ":" in name:
                        _raise(where, None, f"archive member '{name}' points outside the archive")
                zf.extractall(staging)
        except zipfile.BadZipFile as error:
            _raise(where, None, f"not an SSP archive (zip): {error}")
        try:
            staging.rename(target)
        except OSError:
            if not (target / SSD_FILE_NAME).is_file():  # not a concurrent reader's result
                raise
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return target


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

