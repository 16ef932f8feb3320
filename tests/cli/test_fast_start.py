"""The fast start of ``flexcosim run`` (docs/cosimulation.md, "Start-up"): a run of an archive
read before imports neither numpy, FMPy nor lxml and writes the same bytes as the first run;
the cached system equals the one read from the archive; an edited extracted file or another
cache folder makes it read anew; the cached model description equals FMPy's."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flexcosim.system.system_cache import read_archive

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "fmpy", "lxml")
RUN = f"""
import sys
from flexcosim.cli.main import main
status = main(["run", sys.argv[1], "--stop-time", "0.05", "--output", sys.argv[2]])
print({{"status": status, "heavy": [m for m in {HEAVY!r} if m in sys.modules]}})
"""


@pytest.fixture
def archive(built: Path) -> Path:
    return built / "ssp" / "native" / "example1-cf-atsmc.ssp"


def _run(archive: Path, output: Path, cache: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", RUN, str(archive), str(output)], cwd=REPO,
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "FLEXCOSIM_CACHE_DIR": str(cache)})
    assert done.returncode == 0, done.stderr
    return ast.literal_eval(done.stdout.strip().splitlines()[-1])  # the dict printed above


def test_a_second_run_imports_no_numpy_fmpy_or_lxml(archive: Path, tmp_path: Path) -> None:
    first = _run(archive, tmp_path / "first.csv", tmp_path / "cache")
    second = _run(archive, tmp_path / "second.csv", tmp_path / "cache")
    assert first["status"] == second["status"] == 0
    assert set(first["heavy"]) >= {"fmpy", "lxml"}  # the first read checks with FMPy and lxml
    assert second["heavy"] == []
    assert (tmp_path / "first.csv").read_bytes() == (tmp_path / "second.csv").read_bytes()
    assert len((tmp_path / "second.csv").read_text().splitlines()) == 52  # header + 51 rows


def _shape(system) -> tuple:
    return (system.name, system.start_time, system.stop_time, system.step_size,
            {n: (c.fmu, c.parameters, c.step_multiple) for n, c in system.components.items()},
            system.connections, system.power_bonds)


def test_the_cached_system_is_the_one_read(archive: Path, tmp_path: Path, monkeypatch) -> None:
    from flexcosim.system.ssp import read_system

    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path))
    read = read_archive(archive)
    assert len(list((tmp_path / "system").iterdir())) == 1
    cached = read_archive(archive)
    assert cached is not read and _shape(cached) == _shape(read) == _shape(read_system(archive))
    assert cached.source == archive


def test_an_edited_extraction_or_another_cache_reads_anew(archive: Path, tmp_path: Path,
                                                         monkeypatch) -> None:
    import flexcosim.system.ssp

    reads = []
    real = flexcosim.system.ssp.read_system
    monkeypatch.setattr(flexcosim.system.ssp, "read_system", lambda path: reads.append(path) or
                        real(path))
    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path / "a"))
    read_archive(archive)
    read_archive(archive)
    assert len(reads) == 1  # the second from the cache
    folder = next((tmp_path / "a" / "ssp").iterdir())
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text())  # same text, another modification time: not intact
    read_archive(archive)
    assert len(reads) == 2
    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path / "b"))
    read_archive(archive)
    assert len(reads) == 3 and len(list((tmp_path / "b" / "system").iterdir())) == 1


def test_the_cached_description_is_fmpys(archive: Path, tmp_path: Path, monkeypatch) -> None:
    from fmpy import read_model_description

    from flexcosim.master.fmu_instance import FmuCache

    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path))
    system = read_archive(archive)
    for component in system.components.values():
        description, folder = FmuCache().get(component.fmu)
        fmpy = read_model_description(str(Path(folder) / "modelDescription.xml"))
        assert (description.guid, description.modelName) == (fmpy.guid, fmpy.modelName)
        assert description.coSimulation.modelIdentifier == fmpy.coSimulation.modelIdentifier
        assert [(v.name, v.valueReference, v.type, v.causality, v.variability, v.start)
                for v in description.modelVariables] == \
            [(v.name, v.valueReference, v.type, v.causality, v.variability,
              None if v.start is None else str(v.start)) for v in fmpy.modelVariables]
        assert [(u.variable.name, None if u.dependencies is None else
                 [d.name for d in u.dependencies]) for u in description.outputs] == \
            [(u.variable.name, None if u.dependencies is None else
              [d.name for d in u.dependencies]) for u in fmpy.outputs]
    assert len(list((tmp_path / "description").iterdir())) == len(system.components)


def _entries(cache: Path) -> list[Path]:
    return sorted([*(cache / "system").iterdir(), *(cache / "description").iterdir()])


def _read_all(archive: Path) -> tuple:
    from flexcosim.master import fmu_instance

    fmu_instance._EXTRACTED.clear()  # this process's memo of what it read: read the cache again
    system = read_archive(archive)
    FmuCache = fmu_instance.FmuCache
    return _shape(system), [FmuCache().get(c.fmu)[0] for c in system.components.values()]


def test_a_damaged_cache_entry_is_read_anew(archive: Path, tmp_path: Path, monkeypatch) -> None:
    """Flipped bytes, a truncation, another JSON value under a valid checksum: never an
    exception, the entry is read anew from the archive and stored again (then loads)."""
    import json

    from flexcosim.cache import sha256

    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path))
    expected = _read_all(archive)
    originals = {entry: entry.read_bytes() for entry in _entries(tmp_path)}
    assert len(originals) == 4 and all(b.startswith(b'{"format": 3, "sha256": ')
                                       for b in originals.values())
    payload = json.dumps({"name": 7, "components": [[1, 2, 3]]}).encode()
    wrong_types = json.dumps({"format": 3, "sha256": sha256(payload).hexdigest()}).encode()
    for damage in (lambda b: b[:40] + bytes([b[40] ^ 0x10]) + b[41:],
                   lambda b: b[:-30] + bytes(b[-30] ^ 0x01 for _ in (0,)) + b[-29:],
                   lambda b: b[: len(b) // 2], lambda b: b"\xff" * len(b),
                   lambda b: wrong_types + b"\n" + payload):
        for entry, data in originals.items():
            entry.write_bytes(damage(data))
        assert _read_all(archive) == expected
        assert {entry: entry.read_bytes() for entry in _entries(tmp_path)} == originals


def test_a_cache_entry_runs_no_code(archive: Path, tmp_path: Path, monkeypatch) -> None:
    """A pickle planted under an entry's name (pickle.load would run it) is only bytes that
    are not an entry: read anew, nothing run."""
    import pickle

    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path))
    expected = _read_all(archive)
    witness = tmp_path / "ran"

    class Planted:
        def __reduce__(self):
            return (Path.write_text, (witness, "code ran"))

    for entry in _entries(tmp_path):
        entry.write_bytes(pickle.dumps(Planted()))
    assert _read_all(archive) == expected
    assert not witness.exists()
