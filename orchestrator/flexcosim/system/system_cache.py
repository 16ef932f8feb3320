"""Systems read from .ssp archives, kept in the cache folder by the archive's content.

Reading an archive (flexcosim.system.ssp.read_system: the SSD and SSV schemas, the structure, the
check of every connector and parameter against the FMUs' model descriptions) takes lxml, FMPy
and numpy, about half of a short run's start. The checked ``System`` depends only on the
archive's bytes and on the reader, so it is stored pickled under the cache folder
(flexcosim.cache, ``system/``), named after both; the next read of the same archive by the
same code loads it without any of those imports (docs/cosimulation.md, "Start-up"). An entry
is used only while the archive's extracted folder is intact, and an archive that names files
outside itself (``file:`` sources, which its hash does not cover) is never cached.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from flexcosim.cache import MANIFEST, cache_folder, intact, load_entry, sha256, store_entry
from flexcosim.system.model import System

HERE = Path(__file__).resolve().parent
#: The code that decides what read_system returns: a change gives new cache entries.
READER = (*sorted((HERE / "ssp").glob("*.py")), HERE / "model.py", HERE / "system_cache.py")


@lru_cache(maxsize=1)
def reader_digest() -> bytes:
    digest = sha256()
    for path in READER:
        digest.update(path.read_bytes())
    return digest.digest()


def read_archive(path: str | Path) -> System:
    """``read_system(path)`` with its defaults, from the cache when ``path`` is an .ssp
    archive read before by the same code (SspError as read_system raises it)."""
    path = Path(path)
    entry = _entry(path)
    if entry is not None:
        system = _cached(entry)
        if system is not None:
            system.source = path
            return system
    # deferred: the SSP reader (lxml, FMPy, numpy) only when the cache lacks the archive
    from flexcosim.system.ssp import read_system

    system = read_system(path)
    if entry is not None:
        _store(entry, system)
    return system


def _entry(path: Path) -> Path | None:
    if path.suffix.lower() != ".ssp" or not path.is_file():
        return None
    try:
        content = path.read_bytes()
    except OSError:
        return None  # read_system says why
    digest = sha256(content + reader_digest()).hexdigest()[:24]
    return cache_folder("system") / f"{path.stem}-{digest}.pickle"


def _cached(entry: Path) -> System | None:
    value = load_entry(entry)
    if not (isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], System)):
        return None
    system, folder = value
    return system if intact(Path(folder)) else None


def _extracted_folder(system: System) -> Path | None:
    """The archive's extracted folder, if every component's FMU is inside it and no file of
    the archive's own names a ``file:`` source (which the archive's hash does not cover)."""
    fmus = [component.fmu for component in system.components.values()]
    if not fmus:
        return None
    folder = next((p for p in fmus[0].parents if (p / MANIFEST).is_file()), None)
    if folder is None or not all(folder in fmu.parents for fmu in fmus):
        return None
    for text in (*folder.rglob("*.ssd"), *folder.rglob("*.ssv"), *folder.rglob("*.ssm")):
        if b"file:" in text.read_bytes():
            return None
    return folder


def _store(entry: Path, system: System) -> None:
    folder = _extracted_folder(system)
    if folder is not None:
        store_entry(entry, (system, str(folder)))
