"""A batch worker's archives read once (flexcosim.system.system_cache.read_kept): each run gets
a copy it may change, the copy equals a fresh read, and an archive rewritten in place is read
again; a batch run on the kept system records what a fresh read gives, to the bit."""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from flexcosim.runs.run import RunSpec, execute_run
from flexcosim.system import system_cache
from flexcosim.system.ssp import SspError, read_system
from flexcosim.system.system_cache import read_kept

ARCHIVE = Path("ssp") / "native" / "example1-cf-atsmc.ssp"


@pytest.fixture()
def archive(built: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "example1-cf-atsmc.ssp"
    shutil.copyfile(built / ARCHIVE, copy)
    return copy


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_each_read_is_a_copy_equal_to_a_fresh_read(archive: Path) -> None:
    first = read_kept(archive, _digest(archive))
    first.set_parameter("plant.m_tip", 0.123)
    first.components["controller"].step_multiple = 7
    first.connections.clear()
    second = read_kept(archive, _digest(archive))
    assert second == read_system(archive)
    assert second.components["plant"].parameters.get("m_tip") != 0.123
    assert second.components["controller"].step_multiple == 1
    assert second.connections and second is not first


def test_an_archive_rewritten_in_place_is_read_again(archive: Path, built: Path) -> None:
    digest = _digest(archive)
    kept = read_kept(archive, digest)
    shutil.copyfile(built / "ssp" / "native" / "example1-atsmc.ssp", archive)
    os.utime(archive, ns=(1, 1))  # a new modification time even on a coarse clock
    again = read_kept(archive, digest)  # the same stated digest: the file's stat differs
    assert again == read_system(archive)
    assert again.components["controller"].fmu != kept.components["controller"].fmu


def test_an_extraction_no_longer_intact_is_read_again(archive: Path) -> None:
    """An FMU of the archive's extracted folder edited (or removed): the archive is read and
    extracted again, as read_system does, and the run's FMU is the archive's own again."""
    fmu = read_kept(archive, _digest(archive)).components["plant"].fmu
    original = fmu.read_bytes()
    fmu.write_bytes(original + b"edited")
    again = read_kept(archive, _digest(archive)).components["plant"].fmu
    assert again.read_bytes() == original


def test_a_failed_read_is_not_kept(tmp_path: Path) -> None:
    broken = tmp_path / "broken.ssp"
    broken.write_bytes(b"not a zip")
    before = len(system_cache._KEPT)
    for _ in range(2):
        with pytest.raises(SspError, match=r"broken\.ssp"):
            read_kept(broken, "x")
    assert len(system_cache._KEPT) == before


def test_runs_on_the_kept_system_record_what_fresh_reads_give(archive: Path) -> None:
    """Two payloads in turn on the kept system, then the first again from a cleared cache:
    the same records and signals (the second run's parameters never reach the third)."""
    def spec(m_tip: float) -> RunSpec:
        return RunSpec(str(archive), _digest(archive), "gauss-seidel", 1e-2, 2.0, 1.0, 1.0,
                       parameters=(("plant.m_tip", m_tip),))

    kept = [execute_run(spec(m)) for m in (0.0, 0.2, 0.0)]
    system_cache._KEPT.clear()
    fresh = execute_run(spec(0.0))
    assert kept[0]["record"]["metrics"] != kept[1]["record"]["metrics"]
    for outcome in (kept[2], kept[0]):  # assert_equal: nan equals nan, else bit for bit
        np.testing.assert_equal(outcome["record"]["metrics"], fresh["record"]["metrics"])
        np.testing.assert_equal(outcome["record"]["measures"], fresh["record"]["measures"])
        np.testing.assert_equal(outcome["signals"], fresh["signals"])
