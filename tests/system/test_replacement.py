"""Bring your own component (docs/cosimulation.md#bring-your-own-controller): a component of a
loaded archive replaced by another FMU, checked against its connections before anything
runs, with one-line refusals; the parameter values bound to it kept by name or dropped."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexcosim.system.model import SystemDefinitionError
from flexcosim.system.replacement import replace_components
from flexcosim.system.ssp import read_system

ARCHIVE = "example1-cf-atsmc.ssp"


@pytest.fixture()
def system(built: Path):
    return read_system(built / "ssp" / ARCHIVE)


def test_a_controller_fmu_replaces_the_archive_s_and_its_parameters_are_dropped(
        system, pd_controller) -> None:
    bound = list(system.components["controller"].parameters)
    [done] = replace_components(system, {"controller": pd_controller["good"]})
    controller = system.components["controller"]
    assert controller.fmu == pd_controller["good"]
    assert controller.parameters == {}
    assert done.dropped == tuple(bound) and "law" in done.dropped and done.kept == ()
    assert done.note().startswith(f"controller: replaced by PdController.fmu; {len(bound)} "
                                  "parameter value(s) bound to it dropped")


def test_a_bound_value_whose_name_the_new_fmu_has_is_kept(system, pd_controller) -> None:
    system.set_parameter("controller.gain_p", 12.0)
    [done] = replace_components(system, {"controller": pd_controller["good"]})
    assert done.kept == ("gain_p",)
    assert system.components["controller"].parameters == {"gain_p": 12.0}
    assert "kept: gain_p" in done.note()


@pytest.mark.parametrize("variant, component, message", [
    ("wrong_unit", "controller",
     "replacing 'controller' by PdController.fmu: 'controller.u' has unit 'rad', expected 'N.m'"),
    ("missing", "controller",
     "replacing 'controller' by PdController.fmu: 'controller.tau_applied' is missing (the "
     "connection plant.tau_applied -> controller.tau_applied needs an input)"),
    ("good", "reference",
     "replacing 'reference' by PdController.fmu: 'reference.r' has causality 'input', expected "
     "'output' (the connection reference.r -> controller.r)"),
])
def test_a_replacement_that_does_not_fit_is_refused_in_one_line_and_changes_nothing(
        system, pd_controller, variant: str, component: str, message: str) -> None:
    before = (system.components[component].fmu, dict(system.components[component].parameters))
    with pytest.raises(SystemDefinitionError) as refusal:
        replace_components(system, {component: pd_controller[variant]})
    assert str(refusal.value) == message
    after = system.components[component]
    assert (after.fmu, after.parameters) == before


@pytest.mark.parametrize("name, source, message", [
    ("sensor", "x.fmu", "replacing 'sensor': the system has no component 'sensor' "
                        "(components: reference, controller, plant)"),
    ("controller", "missing.fmu", "replacing 'controller': missing.fmu is not an FMU file "
                                  "(give a path to a .fmu, or an object with do_step(t, h))"),
    ("controller", 3.0, "replacing 'controller': float is neither an FMU path nor an object "
                        "with do_step(t, h)"),
])
def test_a_replacement_of_nothing_or_by_nothing_is_refused_in_one_line(
        system, name: str, source: object, message: str) -> None:
    with pytest.raises(SystemDefinitionError) as refusal:
        replace_components(system, {name: source})
    assert str(refusal.value) == message
