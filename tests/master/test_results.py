"""Result files (flexcosim.master.result_files) and what ``flexcosim run`` checks and keeps around them.

The compiled CSV text is held to Python's ``repr`` (the reference: the shortest round-trip
text) on random bit patterns and the edge cases of the format; MAT files are read with
scipy.io.loadmat (a reader we did not write) in the Dymola/OpenModelica layout; a write that
fails (a file-size limit) leaves the earlier file as it was; outputs are refused before the
run, by trying; the extraction caches are checked against their manifests.
"""

from __future__ import annotations

import math
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master import compiled_core as core
from flexcosim.master.result_files import open_writer, python_csv_rows, read_result

REPO_ROOT = Path(__file__).resolve().parents[2]
needs_compiler = pytest.mark.skipif(not core.available(), reason=core.unavailable_reason())
EDGES = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan, 5e-324, -5e-324,
         1.7976931348623157e308, 2.2250738585072014e-308, 2.225073858507201e-308, 1e16, 1e15,
         9999999999999998.0, 1e-4, 9.999999999999999e-05, 1e-5, 123456789012345678.0, 0.1, 0.3,
         1 / 3, 2.0 ** 53, 2.0 ** 53 + 2, 2.0 ** 63, 1e22, 1e23, 5e-310, 100.0, 1e100, 1.5e-300,
         0.001, 12345.678, 4.35, 2.0 ** -1074 * 3]


def _raw(values: np.ndarray) -> memoryview:
    return memoryview(np.ascontiguousarray(values, dtype=np.float64)).cast("B")


@needs_compiler
def test_compiled_csv_text_is_python_repr_on_random_doubles_and_edges() -> None:
    """300,000 doubles of random bits (every exponent, subnormals, NaN payloads), 100,000
    of simulation-like magnitudes and the format's edges: the same bytes as repr."""
    rng = np.random.default_rng(21)
    samples = [np.array(EDGES),
               rng.integers(0, 2 ** 64, size=300_000, dtype=np.uint64).view(np.float64),
               rng.standard_normal(100_000) * 10.0 ** rng.integers(-9, 20, 100_000)]
    for values in samples:
        width = 5 if len(values) % 5 == 0 else 1
        n_rows = len(values) // width
        assert (core.format_csv_rows(_raw(values), n_rows, width)
                == python_csv_rows(_raw(values), n_rows, width))
    assert core.format_csv_rows(_raw(np.array(EDGES[:7])), 1, 7) == \
        b"0.0,-0.0,1.0,-1.0,inf,-inf,nan\n"


COLUMNS = ["plant.theta", "plant.tau_applied", "controller.u"]


def _rows() -> np.ndarray:
    rows = np.random.default_rng(3).standard_normal((50, 4))
    rows[:, 0] = np.arange(50) * 1e-3
    rows[7, 2], rows[9, 3] = -0.0, 1e-300
    return rows


def _write(path: Path, rows: np.ndarray, compiled: bool = False) -> Path:
    writer = open_writer(path, COLUMNS, core.format_csv_rows if compiled else None)
    for block in np.array_split(rows, 3):  # written in blocks, as the recorder does
        writer.write_rows(_raw(block), len(block))
    return writer.close()


@pytest.mark.parametrize("name", ["r.csv", "r.mat", "r.npz"])
def test_every_format_reads_back_to_the_same_doubles_and_names(tmp_path: Path, name: str) -> None:
    rows = _rows()
    back = read_result(_write(tmp_path / name, rows))
    assert back.dtype.names == ("time", *COLUMNS)
    got = np.column_stack([back[column] for column in back.dtype.names])
    assert got.tobytes() == rows.tobytes()
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary left


@needs_compiler
def test_compiled_and_python_csv_writers_write_the_same_bytes(tmp_path: Path) -> None:
    rows = _rows()
    assert (_write(tmp_path / "c.csv", rows, compiled=True).read_bytes()
            == _write(tmp_path / "p.csv", rows).read_bytes())


def test_mat_file_has_the_dymola_layout_for_scipy(tmp_path: Path) -> None:
    """What DyMat-style readers expect of a binTrans trajectory: Aclass, names one a column,
    dataInfo (time: 0 1, the others: 2 j), data_1 = time at start and end, data_2 one column
    a time point."""
    from scipy.io import loadmat

    rows = _rows()
    mat = loadmat(_write(tmp_path / "r.mat", rows), chars_as_strings=False)
    assert ["".join(row).rstrip() for row in mat["Aclass"]] == ["Atrajectory", "1.1", "",
                                                                 "binTrans"]
    assert ["".join(chars).rstrip() for chars in mat["name"].T] == ["time", *COLUMNS]
    info = mat["dataInfo"].T
    assert info.tolist() == [[0, 1, 0, -1]] + [[2, j, 0, -1] for j in range(2, 5)]
    assert mat["data_1"][:, 0].tolist() == [rows[0, 0], rows[-1, 0]]
    assert mat["data_2"].shape == (4, 50)
    assert mat["data_2"].T.tobytes() == rows.tobytes()


# -- flexcosim run --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def native_archive(built: Path) -> Path:
    return built / "ssp" / "native" / "example1-cf-atsmc.ssp"


def flexcosim(*args: str, cache: Path, limit: int | None = None) -> subprocess.CompletedProcess:
    def limited() -> None:  # a file-size limit: writes past it fail with EFBIG
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run([sys.executable, "-m", "flexcosim", *args], cwd=REPO_ROOT,
                          env=dict(os.environ, FLEXCOSIM_CACHE_DIR=str(cache)),
                          capture_output=True, text=True, timeout=300,
                          preexec_fn=limited if limit else None)


def test_run_writes_the_same_columns_and_values_in_every_format(native_archive: Path,
                                                                tmp_path: Path) -> None:
    tables = []
    for name in ("r.csv", "r.mat", "r.npz"):
        done = flexcosim("run", str(native_archive), "--stop-time", "0.2", "--output",
                         str(tmp_path / name), cache=tmp_path / "cache")
        assert done.returncode == 0, done.stderr
        tables.append(read_result(tmp_path / name))
    assert len(tables[0]) == 201 and "plant.theta" in tables[0].dtype.names
    for table in tables[1:]:
        assert table.dtype.names == tables[0].dtype.names
        assert table.tobytes() == tables[0].tobytes()


def test_a_failing_write_keeps_the_earlier_file_and_names_it(native_archive: Path,
                                                            tmp_path: Path) -> None:
    """A 16 kB file-size limit (RLIMIT_FSIZE) stands for a full disk: the run's CSV (about
    400 kB) cannot be written; the earlier good file stays byte for byte, no temporary is left,
    one line names the file."""
    cache, good = tmp_path / "cache", tmp_path / "out" / "good.csv"
    assert flexcosim("run", str(native_archive), "--stop-time", "0.01", "--output", str(good),
                     cache=cache).returncode == 0
    before = good.read_bytes()
    done = flexcosim("run", str(native_archive), "--stop-time", "1", "--output", str(good),
                     cache=cache, limit=16_000)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [f"flexcosim run: error: {good}: cannot write the results "
                                        "(File too large); good.csv kept as it was"]
    assert good.read_bytes() == before
    assert sorted(p.name for p in good.parent.iterdir()) == ["good.csv"]


@pytest.mark.parametrize("options, message", [
    (["--output", "/proc/none/out.csv"], "--output /proc/none/out.csv: cannot create a file in "
                                         "/proc/none (No such file or directory)"),
    (["--output", "{tmp}/r.csv", "--plot", "{tmp}/p.xyz"], "--plot {tmp}/p.xyz: give a file name"),
    (["--output", "{tmp}/r.csv", "--plot", "{tmp}"], "--plot {tmp}: is a folder"),
    (["--output", "{tmp}/r.txt"], "--output {tmp}/r.txt: unknown result format '.txt'"),
    (["--output", "{tmp}/r.csv", "--log", "{archive}"], "--log {archive}: is an input of the run"),
    (["--output", "{tmp}/r.csv", "--log", "{tmp}/r.csv"], "--log {tmp}/r.csv: is also given to"),
    (["--output", "{tmp}/r.csv", "--log", "/proc/none/log.txt"], "--log /proc/none/log.txt: cannot create"),
])
def test_outputs_are_refused_before_the_run(native_archive: Path, tmp_path: Path,
                                            options: list[str], message: str) -> None:
    """Each in one line, before anything runs (no summary line, no result file)."""
    values = {"tmp": str(tmp_path), "archive": str(native_archive)}
    done = flexcosim("run", str(native_archive), "--stop-time", "0.01",
                     *[o.format(**values) for o in options], cache=tmp_path / "cache")
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.startswith(f"flexcosim run: error: {message.format(**values)}"), done.stderr
    assert len(done.stderr.splitlines()) == 1
    assert not (tmp_path / "r.csv").exists()


def test_paper_refuses_an_output_folder_under_a_file_before_running(built: Path,
                                                                   tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("")
    done = flexcosim("paper", "--example", "1", "--build", str(built), "--native", "--out",
                     str(tmp_path / "afile" / "sub"), cache=tmp_path / "cache")
    assert done.returncode == 1 and done.stdout == "", done.stdout
    assert "--out" in done.stderr and len(done.stderr.splitlines()) == 1, done.stderr


# -- caches ---------------------------------------------------------------------------------

def test_a_damaged_cached_extraction_is_extracted_anew(native_archive: Path,
                                                      tmp_path: Path) -> None:
    """A file removed from the cached folder, an edited .ssv: found by the manifest, and the
    archive's own content is used (theta0 stays the archive's)."""
    from flexcosim.system.ssp import read_system

    cache = tmp_path / "ssp"
    system = read_system(native_archive, cache_dir=cache)
    theta0 = system.components["plant"].parameters["theta0"]
    folder = next(cache.iterdir())
    fmu = system.components["plant"].fmu
    fmu.unlink()
    ssv = next(folder.rglob("*plant.ssv"))
    ssv.write_text(ssv.read_text().replace(f'"{theta0}"', '"2.5"'))
    again = read_system(native_archive, cache_dir=cache)
    assert again.components["plant"].fmu.is_file()
    assert again.components["plant"].parameters["theta0"] == theta0


def test_each_fmu_is_extracted_once_per_process_and_runs_alike(native_archive: Path,
                                                              tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch
                                                              ) -> None:
    """Two runs in one process share the cached extraction (one folder per FMU, under the
    cache folder) and give the same rows to the bit; a removed cached file is extracted anew."""
    from flexcosim.master import fmu_instance as slave
    from flexcosim.master.execution import Master
    from flexcosim.system.ssp import read_system

    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(tmp_path))
    system = read_system(native_archive)
    first = Master(system, 0.001).run(stop_time=0.05)
    folders = sorted((tmp_path / "fmu").iterdir())
    assert len(folders) == 3
    shutil.rmtree(folders[0] / "binaries")
    second = Master(system, 0.001).run(stop_time=0.05)
    assert first.ok and second.ok and len(first.data) == 51
    assert first.data.tobytes() == second.data.tobytes()
    assert sorted((tmp_path / "fmu").iterdir()) == folders
    assert (folders[0] / "binaries").is_dir()
    assert sum(Path(folder).parent == tmp_path / "fmu" for _, folder in slave._EXTRACTED.values()) == 3
