"""The structural part of a wiring planned once per process (flexcosim.master.wiring): a second
run of the same structure takes the plan and wires what a first wiring gives, in lists of its
own; another record is another plan; a system failing the connection check is refused at
every run and never kept; the parameters are checked at every run."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexcosim.master import wiring as wiring_module
from flexcosim.master.execution import Master
from flexcosim.master.wiring import Wiring
from flexcosim.system.model import Connection, SystemDefinitionError
from flexcosim.system.system_cache import read_archive

ARCHIVE = Path("ssp") / "native" / "example1-cf-atsmc.ssp"


def _wired(archive: Path, record: list[str] | None = None, **parameters: float) -> Wiring:
    system = read_archive(archive)
    for reference, value in parameters.items():
        system.set_parameter(reference.replace("__", "."), value)
    seen: list[Wiring] = []
    result = Master(system, 0.01, record=record).run(stop_time=0.05, inspect=seen.append)
    assert result.ok
    return seen[0]


def _ports(wiring: Wiring) -> tuple:
    return (wiring.columns, wiring.inputs,
            {i.name: list(i.output_names) for i in wiring.instances}, wiring.parameters)


def test_a_second_run_takes_the_plan_and_wires_the_same(built: Path) -> None:
    wiring_module._PLANS.clear()
    first = _wired(built / ARCHIVE)
    assert len(wiring_module._PLANS) == 1
    plan = next(iter(wiring_module._PLANS.values()))
    first.columns.clear()  # a run's own lists: the plan is not changed through them
    first.inputs["plant"].clear()
    second = _wired(built / ARCHIVE)
    assert next(iter(wiring_module._PLANS.values())) is plan
    wiring_module._PLANS.clear()
    assert _ports(second) == _ports(_wired(built / ARCHIVE))  # as planned afresh


def test_another_record_is_another_plan_and_parameters_are_checked_each_run(built: Path) -> None:
    wiring_module._PLANS.clear()
    everything = _wired(built / ARCHIVE)
    two = _wired(built / ARCHIVE, record=["plant.theta", "controller.u"])
    assert len(wiring_module._PLANS) == 2
    assert two.columns == [("plant", "theta"), ("controller", "u")] != everything.columns
    heavy = _wired(built / ARCHIVE, plant__m_tip=0.15)
    assert heavy.parameters["plant"]["m_tip"] == 0.15 != everything.parameters["plant"].get("m_tip")
    system = read_archive(built / ARCHIVE)
    system.set_parameter("plant.no_such_parameter", 1.0)
    for _ in range(2):
        with pytest.raises(SystemDefinitionError, match="no_such_parameter"):
            Master(system, 0.01).run(stop_time=0.05)


def test_a_system_failing_the_connection_check_is_refused_at_every_run(built: Path) -> None:
    wiring_module._PLANS.clear()
    _wired(built / ARCHIVE)
    system = read_archive(built / ARCHIVE)
    system.connections.append(Connection("plant", "no_such_output", "controller", "y"))
    for _ in range(2):
        with pytest.raises(SystemDefinitionError, match="no_such_output"):
            Master(system, 0.01).run(stop_time=0.05)
    assert len(wiring_module._PLANS) == 1
