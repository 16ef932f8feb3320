"""Instances reused through fmi2Reset (flexcosim.master.fmu_instance.reuse_instances, what batch workers
turn on) give the rows of fresh instances to the bit, on the native and the pythonfmu FMUs,
also after a run with other parameter values; and the reuse really happens (the component
handed to the next run is the one the last run reset)."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexcosim.master import fmu_instance as slave
from flexcosim.master.execution import Master
from flexcosim.system.system_cache import read_archive

STOP = 0.3  # s: 300 steps at 1 ms, past the first transient of the controller


@pytest.fixture
def reuse():
    slave._PARKED.clear()  # what earlier batch runs of this process parked (a map's measure_point)
    slave.reuse_instances(True)
    try:
        yield slave._PARKED
    finally:
        slave.reuse_instances(False)
        slave._PARKED.clear()


def _run(archive: Path, core: str, **parameters: float) -> bytes:
    system = read_archive(archive)
    for reference, value in parameters.items():
        system.set_parameter(reference.replace("__", "."), value)
    result = Master(system, 0.001, algorithm="jacobi", core=core).run(stop_time=STOP)
    assert result.ok and len(result.data) == round(STOP / 0.001) + 1
    return result.data.tobytes()


@pytest.mark.parametrize("kind, core", [("native", "compiled"), ("pythonfmu", "python")])
def test_a_reset_instance_gives_the_rows_of_a_fresh_one(built: Path, reuse, kind: str,
                                                       core: str) -> None:
    archive = built / "ssp" / ("native" if kind == "native" else "") / "example1-cf-atsmc.ssp"
    slave.reuse_instances(False)
    fresh = _run(archive, core)
    fresh_heavy = _run(archive, core, plant__m_tip=0.15)
    slave.reuse_instances(True)
    assert not reuse
    assert _run(archive, core) == fresh  # fresh instances, parked at the end
    parked = {key: [entry[0] for entry in entries] for key, entries in reuse.items()}
    assert len(parked) == 3 and all(len(c) == 1 for c in parked.values())
    assert _run(archive, core, plant__m_tip=0.15) == fresh_heavy  # the parked ones, reset
    assert {key: [entry[0] for entry in entries] for key, entries in reuse.items()} == parked
    assert _run(archive, core) == fresh  # reset after other parameter values
