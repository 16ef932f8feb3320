"""Systems read from .ssp archives, kept in the cache folder by the archive's content.

Reading an archive (flexcosim.system.ssp.read_system: the SSD and SSV schemas, the structure, the
check of every connector and parameter against the FMUs' model descriptions) takes lxml, FMPy
and numpy, about half of a short run's start. The checked ``System`` depends only on the
archive's bytes and on the reader, so it is stored as JSON under the cache folder
(flexcosim.cache, ``system/``: no code runs on loading it, a damaged entry is read anew),
named after both; the next read of the same archive by the
same code loads it without any of those imports (docs/cosimulation.md, "Start-up"). An entry
is used only while the archive's extracted folder is intact, and an archive that names files
outside itself (``file:`` sources, which its hash does not cover) is never cached.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from flexcosim.cache import MANIFEST, cache_folder, intact, load_entry, sha256, store_entry
from flexcosim.system.model import Component, Connection, PowerBond, PowerBondPort, System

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
    return cache_folder("system") / f"{path.stem}-{digest}.json"


def _cached(entry: Path) -> System | None:
    value = load_entry(entry, _decoded)
    if value is None:
        return None
    system, folder = value
    return system if intact(folder) else None


def _encoded(system: System, folder: Path) -> dict:
    """The system as JSON values (parameters keep their int, float, bool or str type)."""
    return {"name": system.name, "start_time": system.start_time,
            "stop_time": system.stop_time, "step_size": system.step_size,
            "components": [[c.name, str(c.fmu), c.parameters, c.step_multiple]
                           for c in system.components.values()],
            "connections": [[c.start_component, c.start_variable, c.end_component,
                             c.end_variable] for c in system.connections],
            "power_bonds": [[b.name, [[p.component, p.effort, p.flow] for p in b.ports]]
                            for b in system.power_bonds],
            "folder": str(folder)}


def _typed(value: object, *kinds: type) -> object:
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise TypeError(f"{value!r} is not {kinds}")
    return value


def _text(value: object) -> str:
    return _typed(value, str)


def _decoded(value: dict) -> tuple[System, Path]:
    """``_encoded``'s inverse; TypeError, ValueError or KeyError if anything is not as
    written (a damaged entry)."""
    number, maybe = (int, float), (int, float, type(None))
    system = System(_text(value["name"]), start_time=float(_typed(value["start_time"], *number)),
                    stop_time=_typed(value["stop_time"], *maybe),
                    step_size=_typed(value["step_size"], *maybe))
    for name, fmu, parameters, multiple in value["components"]:
        values = {_text(k): _typed(v, int, float, bool, str) for k, v in parameters.items()}
        system.components[_text(name)] = Component(name, Path(_text(fmu)), values,
                                                   _typed(multiple, int))
    system.connections = [Connection(*map(_text, c)) for c in value["connections"]]
    system.power_bonds = [PowerBond(_text(name), tuple(PowerBondPort(*map(_text, port))
                                                       for port in ports))
                          for name, ports in value["power_bonds"]]
    if any(len(bond.ports) != 2 for bond in system.power_bonds):
        raise ValueError("a power bond has two ports")
    return system, Path(_text(value["folder"]))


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
        store_entry(entry, _encoded(system, folder))
