"""The adaptive macro step on the compiled core (flexcosim.master.compiled_adaptive) against
the Python loop (flexcosim.master.adaptive), through FMI on the native archives: the same
rows, step log, counts and FMU states to the bit, with rejections and rollbacks, on the
sinusoid and on pick-and-place, and the same one-line end at --min-step; what it cannot step
falls back to the Python loop under --core auto and is refused in one line under compiled.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from flexcosim.master import compiled_adaptive
from flexcosim.master.adaptive import AdaptiveSettings
from flexcosim.master.execution import Master
from flexcosim.system.model import SystemDefinitionError
from flexcosim.system.ssp import read_system


@pytest.fixture(scope="module")
def native(built: Path) -> Path:
    folder = built / "ssp" / "native"
    if not folder.is_dir() or not compiled_adaptive.available():
        pytest.skip("no native archives or no C compiler")
    return folder


def _run(archive: Path, settings: AdaptiveSettings, stop: float, core: str):
    states: list[bytes] = []
    result = Master(read_system(archive), adaptive=settings, core=core).run(
        stop_time=stop, inspect=lambda wiring: states.extend(
            i.serialized_state() for i in wiring.instances))
    return result, states


def _log(result) -> tuple:
    log = result.steps
    return (log.start, log.length, log.error, log.accepted, log.points, log.do_steps,
            log.rollbacks, log.forced)


@pytest.mark.parametrize(("name", "tolerance", "initial", "stop"), [
    ("example1-cf-atsmc.ssp", 1e-3, 0.02, 0.5),             # rejections at the start
    ("example1-ladrc-pick-and-place.ssp", 1e-2, 1e-3, 3.5),  # moves and rests
])
def test_the_compiled_loop_is_the_python_loop_to_the_bit(native: Path, name: str,
                                                         tolerance: float, initial: float,
                                                         stop: float) -> None:
    settings = AdaptiveSettings(rtol=tolerance, atol=tolerance, initial_step=initial)
    python, python_states = _run(native / name, settings, stop, "python")
    compiled, compiled_states = _run(native / name, settings, stop, "compiled")
    assert python.ok and compiled.ok, (python.error, compiled.error)
    assert python.steps.n_rejected > 0 and python.steps.n_accepted > 100
    assert compiled.data.tobytes() == python.data.tobytes()
    assert _log(compiled) == _log(python)
    assert compiled_states == python_states


def test_both_loops_end_alike_at_the_min_step(native: Path) -> None:
    settings = AdaptiveSettings(rtol=1e-8, atol=1e-8, min_step=1e-3, initial_step=1e-3)
    python, _ = _run(native / "example1-cf-atsmc.ssp", settings, 0.1, "python")
    compiled, _ = _run(native / "example1-cf-atsmc.ssp", settings, 0.1, "compiled")
    assert "for 10 steps in a row" in str(python.error)
    assert str(compiled.error) == str(python.error)
    assert compiled.data.tobytes() == python.data.tobytes() and _log(compiled) == _log(python)


def test_what_the_compiled_loop_cannot_step(native: Path) -> None:
    archive = native / "example1-cf-atsmc.ssp"
    doubling = AdaptiveSettings(rtol=1e-2, atol=1e-2, estimate="doubling")
    with pytest.raises(SystemDefinitionError, match="not an error estimate other than prediction"):
        Master(read_system(archive), adaptive=doubling, core="compiled")
    auto, _ = _run(archive, doubling, 0.05, "auto")  # the Python loop, as before
    python, _ = _run(archive, doubling, 0.05, "python")
    assert auto.ok and auto.data.tobytes() == python.data.tobytes()
