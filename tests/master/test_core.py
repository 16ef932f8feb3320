"""The compiled stepping core (flexcosim/master/compiled_core.c) against the Python loop, on the real FMUs.

Both loops must give bit-identical results: every golden case is run with each core and its
CSV hash compared with tests/helpers/golden.json (test_golden runs the default, which is the
compiled core where a C compiler is present); failures must name the same component, call
and time and keep the same rows; without a C compiler the Python loop is the fallback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from golden_cases import CASES, GOLDEN_FILE, run_case

from flexcosim.master import compiled_core as core
from flexcosim.master.execution import Master
from flexcosim.system.model import System, SystemDefinitionError

REPO_ROOT = Path(__file__).resolve().parents[2]
GOLDEN = json.loads(GOLDEN_FILE.read_text())
CONNECTIONS = (("reference.r", "controller.r"), ("reference.dr", "controller.dr"),
               ("reference.ddr", "controller.ddr"), ("plant.theta", "controller.y"),
               ("controller.u", "plant.tau"), ("plant.tau_applied", "controller.tau_applied"))
needs_compiler = pytest.mark.skipif(not core.available(), reason=core.unavailable_reason())


def loop(built: Path, reference: dict | None = None, multiple: int = 1) -> System:
    system = System("core")
    for name, model in (("reference", "ReferenceGenerator"), ("controller", "NesoAtsmcController"),
                        ("plant", "FlexibleLinkPlant")):
        system.add_component(name, built / "fmus" / f"{model}.fmu")
    system.components["reference"].parameters.update(reference or {})
    system.components["controller"].parameters["law"] = 1
    system.components["controller"].step_multiple = multiple
    for start, end in CONNECTIONS:
        system.connect(start, end)
    system.step_size = 1e-3
    return system


@needs_compiler
@pytest.mark.parametrize("core_name", ["python", "compiled"])
@pytest.mark.parametrize(("name", "archive", "options"), CASES, ids=[c[0] for c in CASES])
def test_golden_cases_with_each_core(built: Path, tmp_path: Path, name: str, archive: str,
                                     options: tuple[str, ...], core_name: str) -> None:
    digest, last = run_case(built, archive, (*options, "--core", core_name), tmp_path)
    assert (digest, last) == (GOLDEN[name]["sha256"], GOLDEN[name]["last_row"]), name


@needs_compiler
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("multiple", [1, 3])
def test_same_rows_with_an_output_interval_and_a_stop_between_points(
        built: Path, algorithm: str, multiple: int) -> None:
    """Law 1 (switching: any difference grows), a 3 ms controller, every 2nd row recorded,
    a stop time 0.5 ms after a point: the shortened last step and the multi-rate phases."""
    system = loop(built, multiple=multiple)
    runs = [Master(system, algorithm=algorithm, output_interval=2e-3, core=name).run(stop_time=1.2345)
            for name in ("python", "compiled")]
    assert all(run.ok for run in runs), [run.error for run in runs]
    assert runs[0].data.tobytes() == runs[1].data.tobytes()
    assert runs[0].steps_done == runs[1].steps_done == 1235


@needs_compiler
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("record, call", [(None, "output check"), (["plant.theta"], "fmi2DoStep")])
def test_failures_name_the_same_component_call_and_time(built: Path, algorithm: str,
                                                        record: list[str] | None, call: str) -> None:
    """Law 1 with beta1 = 1e308 (no range can refuse a large gain) overflows to u = -inf after
    a few steps: the finiteness check stops at the controller's u when it is recorded, else
    the plant's doStep refuses the infinite torque (fmi2Error)."""
    system = loop(built)
    system.components["controller"].parameters["beta1"] = 1e308
    runs = [Master(system, 1e-3, algorithm, record=record, core=name).run(stop_time=1.5)
            for name in ("python", "compiled")]
    errors = [run.error for run in runs]
    assert all(error is not None and error.call == call for error in errors), errors
    assert str(errors[0]) == str(errors[1])
    assert runs[0].steps_done == runs[1].steps_done
    assert runs[0].data.tobytes() == runs[1].data.tobytes()
    assert np.all(np.isfinite(runs[1].data["time"])) and 0.0 < errors[1].time < 1.5


def test_without_a_compiler_the_python_loop_runs(built: Path, tmp_path: Path) -> None:
    """CC names no compiler and the cache is empty: auto falls back, compiled says why."""
    env = dict(os.environ, CC=str(tmp_path / "no-cc"), XDG_CACHE_HOME=str(tmp_path / "cache"))
    archive = str(built / "ssp" / "example1-cf-atsmc.ssp")
    base = [sys.executable, "-m", "flexcosim", "run", archive, "--stop-time", "0.1"]
    auto = subprocess.run([*base, "--output", str(tmp_path / "a.csv")], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert auto.returncode == 0, auto.stderr
    forced = subprocess.run([*base, "--core", "compiled", "--output", str(tmp_path / "b.csv")],
                            cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert forced.returncode == 1
    assert forced.stderr.splitlines() == [
        f"flexcosim run: error: --core compiled: the compiled stepping core is not available: "
        f"no C compiler ('{tmp_path / 'no-cc'}' not found) (use --core python)"]


def test_unknown_core_is_refused(built: Path) -> None:
    with pytest.raises(SystemDefinitionError, match="unknown stepping core 'fortran'"):
        Master(loop(built), core="fortran")


@needs_compiler
def test_the_structures_mirrored_by_ctypes_match_core_c() -> None:
    """Every ctypes structure has its C structure's size (fc_struct_sizes), and a mirror that
    differs is refused in one line naming the structure and both sizes."""
    import ctypes

    library = core._library()
    core._check_layout(library, Path("core.so"))  # the real mirrors pass

    class Shorter(ctypes.Structure):
        _fields_ = [("kind", ctypes.c_int)]

    wrong = dict(core.MIRRORED, fc_op=Shorter)
    original = core.MIRRORED
    try:
        core.MIRRORED = wrong
        with pytest.raises(core.CoreUnavailableError) as refused:
            core._check_layout(library, Path("core.so"))
    finally:
        core.MIRRORED = original
    message = str(refused.value)
    assert "\n" not in message
    assert f"fc_op {ctypes.sizeof(core._Op)} bytes in C, {ctypes.sizeof(Shorter)} in core.py" \
        in message


@needs_compiler
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("order", [1, 2])
def test_extrapolation_in_the_compiled_core_equals_the_python_loop(built: Path, algorithm: str,
                                                                  order: int) -> None:
    """The compiled core extrapolates as flexcosim/master/extrapolation.py, bit for bit, up to a
    shortened last step (stop 0.3005 s at 1 ms: the mean over the half step)."""
    runs = [Master(loop(built), algorithm=algorithm, core=name, extrapolation=order)
            .run(stop_time=0.3005) for name in ("python", "compiled")]
    assert runs[0].ok and runs[1].ok and runs[0].last_step
    assert runs[0].data.tobytes() == runs[1].data.tobytes()
    held = Master(loop(built), algorithm=algorithm, core="compiled").run(stop_time=0.3005)
    assert held.data.tobytes() != runs[1].data.tobytes()


@needs_compiler
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("order", [1, 2])
def test_extrapolation_of_the_continuous_reading_is_bit_for_bit_in_the_compiled_core(
        built: Path, algorithm: str, order: int) -> None:
    """The native LADRC read as the continuous law, where the outputs are read at the
    exchanged inputs (Gauss-Seidel: the exchanged values set, the re-read plant read at every
    step, the means set last; Jacobi: the polynomial's value at the point set before the
    reads): the compiled core's rows equal the Python loop's to the bit, with an output
    interval and a shortened last step."""
    from flexcosim.system.ssp import read_system

    def system() -> System:
        loaded = read_system(built / "ssp" / "native" / "example1-ladrc.ssp")
        loaded.components["controller"].parameters["reading"] = 2
        return loaded

    runs = [Master(system(), step_size=1e-3, algorithm=algorithm, core=name, extrapolation=order,
                   output_interval=3e-3).run(stop_time=0.2005) for name in ("python", "compiled")]
    assert runs[0].ok and runs[1].ok and runs[0].last_step
    assert runs[0].data.tobytes() == runs[1].data.tobytes()
