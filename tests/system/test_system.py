"""The system check shared by the SSP reader and the master (flexcosim.system.model), against the
real FMUs' model descriptions (read by FMPy from the built FMUs), and ``integer_multiple``.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.model_description import ScalarVariable

from flexcosim.system.model import (
    System,
    SystemDefinitionError,
    check_system,
    integer_multiple,
)

NAMES = {"plant": "FlexibleLinkPlant", "controller": "NesoAtsmcController",
         "reference": "ReferenceGenerator"}


@pytest.fixture(scope="module")
def variables(built: Path) -> dict[str, dict[str, ScalarVariable]]:
    """component -> {name: FMPy ScalarVariable} from the built FMUs."""
    return {name: {v.name: v for v in read_model_description(
        str(built / "fmus" / f"{model}.fmu")).modelVariables} for name, model in NAMES.items()}


def loop(built: Path) -> System:
    system = System("check")
    for name, model in NAMES.items():
        system.add_component(name, built / "fmus" / f"{model}.fmu")
    system.connect("reference.r", "controller.r")
    system.connect("plant.theta", "controller.y")
    system.connect("controller.u", "plant.tau")
    return system


def message(system: System, variables) -> str:
    with pytest.raises(SystemDefinitionError) as caught:
        check_system(system, variables)
    text = str(caught.value)
    assert "\n" not in text
    return text


def test_a_valid_system_passes_and_values_are_converted(built: Path, variables) -> None:
    system = loop(built)
    system.set_parameter("plant.m_tip", 1)           # an int for a Real: exact, becomes 1.0
    system.set_parameter("controller.law", 2.0)      # an integral float for an Integer
    converted = check_system(system, variables)
    assert converted["plant"] == {"m_tip": 1.0} and isinstance(converted["plant"]["m_tip"], float)
    assert converted["controller"] == {"law": 2} and isinstance(converted["controller"]["law"], int)
    assert system.components["plant"].parameters["m_tip"] == 1  # the system is not changed


@pytest.mark.parametrize("start, end, words", [
    ("plant.nope", "controller.dr", "FlexibleLinkPlant.fmu ('plant') has no variable 'nope'"),
    ("controller.y", "plant.tau_ext", "'controller.y' has causality 'input', a connection start "
                                      "must be an output"),
    ("reference.r", "plant.theta", "'plant.theta' has causality 'output', a connection end must "
                                   "be an input"),
    ("reference.dr", "controller.r", "input 'controller.r' is already driven by reference.r -> "
                                     "controller.r"),
])
def test_connections(built: Path, variables, start: str, end: str, words: str) -> None:
    system = loop(built)
    system.connect(start, end)
    assert words in message(system, variables)


@pytest.mark.parametrize("reference, value, words", [
    ("plant.nope", 1.0, "parameter 'plant.nope': FlexibleLinkPlant.fmu has no variable 'nope'"),
    ("plant.theta", 0.1, "parameter 'plant.theta': the FMU variable has causality 'output'"),
    ("controller.law", 2.5, "parameter 'controller.law' is Integer in the FMU, but the value 2.5 "
                            "is Real"),
    ("plant.m_tip", "abc", "parameter 'plant.m_tip' is Real in the FMU, but the value 'abc' is "
                           "String"),
    ("plant.m_tip", True, "is Real in the FMU, but the value True is Boolean"),
])
def test_parameters(built: Path, variables, reference: str, value, words: str) -> None:
    system = loop(built)
    system.set_parameter(reference, value)
    assert words in message(system, variables)


def test_initial_exact_does_not_make_a_variable_settable(built: Path, variables) -> None:
    """The reader's rule for everyone: only causality parameter or input can be set, whatever
    the variable's initial attribute (the master once accepted initial="exact")."""
    local = ScalarVariable("shadow", valueReference=999, causality="local", variability="continuous",
                           initial="exact")
    local.type = "Real"
    system = loop(built)
    system.set_parameter("plant.shadow", 1.0)
    with_local = dict(variables, plant={**variables["plant"], "shadow": local})
    assert "causality 'local' and variability 'continuous', it cannot be set" in message(
        system, with_local)


@pytest.mark.parametrize("reference, value, words", [
    ("plant.n_modes", 1e300, "is Integer in the FMU, and 1e+300 does not fit an fmi2Integer "
                             "(-2147483648 to 2147483647)"),
    ("plant.n_modes", 2 ** 31, "does not fit an fmi2Integer"),
    ("plant.m_tip", 10 ** 400, "is Real in the FMU, and 1000"),
    ("plant.m_tip", True, "is Real in the FMU, but the value True is Boolean"),
])
def test_values_a_c_int_or_a_double_cannot_hold_are_refused(built: Path, variables, reference: str,
                                                              value, words: str) -> None:
    """Before the fold into the one check, the master passed 1e300 for an Integer on to
    ctypes.c_int, which wraps it (the FMU then saw 0); the SSP reader refused it."""
    system = loop(built)
    system.set_parameter(reference, value)
    text = message(system, variables)
    assert text.startswith(f"parameter '{reference}' ") and words in text


def test_enumeration_by_item_name(built: Path, variables) -> None:
    """FMPy's own ScalarVariable and SimpleType, as read_model_description builds them."""
    from fmpy.model_description import Item, SimpleType

    mode = ScalarVariable("mode", valueReference=998, causality="parameter", variability="fixed")
    mode.type = "Enumeration"
    mode.declaredType = SimpleType("Mode", type="Enumeration")
    mode.declaredType.items = [Item("rk4", value="1"), Item("dopri5", value="2")]
    extended = dict(variables, plant={**variables["plant"], "mode": mode})
    system = loop(built)
    system.set_parameter("plant.mode", "dopri5")
    assert check_system(system, extended)["plant"] == {"mode": 2}
    system.set_parameter("plant.mode", "euler")
    assert "'euler' is not one of its items: rk4 (1), dopri5 (2)" in message(system, extended)


def test_errors_can_be_located_by_the_caller(built: Path, variables) -> None:
    """The reader passes ``error`` to name the file and line of the offending element."""
    system = loop(built)
    system.connect("plant.theta", "reference.nope")

    def located(key, text: str) -> Exception:
        return ValueError(f"line {key[1] + 40}: {text}")

    with pytest.raises(ValueError, match=r"^line 43: connection plant.theta -> reference.nope"):
        check_system(system, variables, located)


@pytest.mark.parametrize("value, base, expected", [
    (5e-3, 1e-3, 5), (1e-3, 1e-3, 1), (0.3, 0.1, 3), (1e-3 * (1 + 1e-10), 1e-3, 1)])
def test_integer_multiple(value: float, base: float, expected: int) -> None:
    assert integer_multiple(value, base, "x") == expected


@pytest.mark.parametrize("value", [1.5e-3, 0.0, -2e-3, 1e-4, math.inf, math.nan])
def test_integer_multiple_refuses(value: float) -> None:
    with pytest.raises(SystemDefinitionError, match=rf"^--output-interval {value!r} is not an "
                                                    r"integer multiple \(>= 1\) of 0.001 s$"):
        integer_multiple(value, 1e-3, f"--output-interval {value!r}")
