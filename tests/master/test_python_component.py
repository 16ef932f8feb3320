"""An in-process component (flexcosim.master.python_component): the PD law of
tests/helpers/pd_law.py as a Python object in place of the archive's controller gives the
run of the same law as a pythonfmu FMU (tests/helpers/byo_fmus.py) to the bit: the same code
on the same doubles, set before the step and read after it, under both schemes and whatever
loop steps the FMU (docs/cosimulation.md#bring-your-own-controller)."""

from __future__ import annotations

import ctypes
from pathlib import Path

import pytest
from pd_law import PdLaw

from flexcosim.master.python_component import PythonComponent
from flexcosim.runs.replaced_run import load_replaced, run_system
from flexcosim.system.model import SystemDefinitionError

ARCHIVE = "example1-cf-atsmc.ssp"
STOP_TIME = 1.0


@pytest.fixture(scope="module")
def archive(built: Path) -> Path:
    return built / "ssp" / ARCHIVE


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_a_python_pd_object_runs_as_the_pd_fmu_to_the_bit(archive: Path, pd_controller,
                                                          algorithm: str) -> None:
    law = PdLaw()
    by_object = run_system(archive, {"controller": law}, stop_time=STOP_TIME, algorithm=algorithm)
    by_fmu = run_system(archive, {"controller": pd_controller["good"]}, stop_time=STOP_TIME,
                        algorithm=algorithm)
    assert by_object.ok and by_fmu.ok
    assert by_object.data.dtype.names == by_fmu.data.dtype.names
    assert "controller.u" in by_object.data.dtype.names
    assert by_object.data.tobytes() == by_fmu.data.tobytes()
    assert law.y_previous is None and law.u == 0.0  # the run stepped its own copy


def test_the_object_s_parameters_are_dropped_and_its_connectors_checked(archive: Path) -> None:
    _, [done] = load_replaced(archive, {"controller": PdLaw()})
    assert done.source == "PdLaw" and "law" in done.dropped and done.kept == ()

    class NoTorque:
        y = r = dr = ddr = tau_applied = 0.0

        def do_step(self, t: float, h: float) -> None:
            pass

    with pytest.raises(SystemDefinitionError) as refusal:
        load_replaced(archive, {"controller": NoTorque()})
    assert str(refusal.value) == ("replacing 'controller' by NoTorque: 'controller.u' is missing "
                                  "(the connection controller.u -> plant.tau needs an output)")


def test_the_compiled_core_is_refused_in_one_line(archive: Path) -> None:
    with pytest.raises(SystemDefinitionError) as refusal:
        run_system(archive, {"controller": PdLaw()}, stop_time=0.01, core="compiled")
    assert str(refusal.value) == ("the compiled stepping core cannot call Python: controller is "
                                  "in-process (core 'auto' or 'python' runs on the Python loop)")


class FailingLaw(PdLaw):
    """The PD law, failing at its 101st step."""

    def do_step(self, t: float, h: float) -> bool:
        if t >= 0.1 - 1e-9:
            raise ZeroDivisionError("no gain left")
        return super().do_step(t, h)


class RefusingLaw(PdLaw):
    """The PD law, refusing its 101st step (do_step returns False)."""

    def do_step(self, t: float, h: float) -> bool:
        return t < 0.1 - 1e-9 and super().do_step(t, h)


@pytest.mark.parametrize("law, message", [
    (FailingLaw, "ZeroDivisionError: no gain left"),
    (RefusingLaw, "RuntimeError: do_step returned False"),
])
def test_an_exception_in_do_step_ends_the_run_as_a_failed_fmu_call(archive: Path, law: type,
                                                                   message: str) -> None:
    result = run_system(archive, {"controller": law()}, stop_time=STOP_TIME)
    assert str(result.error) == f"controller: do_step failed at t = 0.1 s: {message}"
    assert result.steps_done == 100 and len(result.data) == 101


class OwnState(PdLaw):
    """The PD law with its own state get/set (counted)."""

    calls = 0

    def get_state(self) -> tuple:
        OwnState.calls += 1
        return (self.y_previous, self.u, self.e)

    def set_state(self, state: tuple) -> None:
        self.y_previous, self.u, self.e = state


@pytest.mark.parametrize("law_class", [PdLaw, OwnState])
def test_state_get_and_set_return_the_object_to_where_it_was(archive: Path,
                                                             law_class: type) -> None:
    """deepcopy by default, the object's own get_state/set_state where it has them: a step
    taken again from a restored state, with the same inputs, gives the same outputs."""
    system, _ = load_replaced(archive, {"controller": law_class()})
    component = PythonComponent(system.components["controller"])
    component.prepare(["y", "r", "dr"], ["u", "e"])
    component.instantiate(0.0, 1.0)
    component.input_values[:] = [1.0, 0.0, 1.0]
    component.set_inputs()
    component.do_step(0.0, 1e-3)
    state = component.get_state(ctypes.c_void_p())
    component.input_values[:] = [0.9, 0.001, 1.0]
    component.set_inputs()
    component.do_step(1e-3, 1e-3)
    component.get_outputs()
    first = list(component.output_values)
    component.set_state(state)
    component.set_inputs()
    component.do_step(1e-3, 1e-3)
    component.get_outputs()
    assert list(component.output_values) == first and first[0] != 0.0
    component.free_state(state)
    assert law_class is PdLaw or OwnState.calls == 1


def test_input_derivatives_go_to_the_fmus_that_take_them_beside_an_object(built: Path) -> None:
    """The native plant declares canInterpolateInputs; the object's inputs are held."""
    from flexcosim.master.execution import Master

    native = built / "ssp" / "native" / ARCHIVE
    if not native.is_file():
        pytest.skip("no native FMUs: the build found no C compiler")
    system, _ = load_replaced(native, {"controller": PdLaw()})
    result = Master(system, algorithm="jacobi", input_derivatives=True).run(stop_time=0.2)
    assert result.ok and result.input_derivatives and len(result.data) == 201
