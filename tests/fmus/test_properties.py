"""Property-based tests of the command line: over the options of ``study`` and ``sweep`` and
over the FMUs' parameter space (through ``flexcosim run --set``), every call ends in bounded
time with either a result (exit 0) or one line on stderr (non-zero exit), never a traceback.

Each example is a real ``flexcosim`` subprocess on the real archives, with a time limit (a hang
fails the example). The normal suite runs a few derandomized examples per property (the same
ones on every machine); FLEXCOSIM_PROPERTY_EXAMPLES=200 runs a longer, random search.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexcosim.system.ssp import fmu_variables, read_system

REPO_ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = int(os.environ.get("FLEXCOSIM_PROPERTY_EXAMPLES", "0")) or None
LONG = EXAMPLES is not None

#: Time one example may take before it counts as a hang [s] (a loaded 2-core machine).
EXAMPLE_TIMEOUT = 120


def _settings(normal_examples: int):
    return settings(max_examples=EXAMPLES or normal_examples, deadline=None,
                    derandomize=not LONG, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _number_text(value: float | int | str) -> str:
    return value if isinstance(value, str) else repr(value)


#: Numbers an option may be given: sensible ones, edge cases and nonsense.
NUMBERS = st.one_of(
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, math.nan, math.inf, -math.inf, "abc", "1e-3x"]),
    st.floats(min_value=-1.0, max_value=1.0, allow_nan=False),
)
STEPS = st.one_of(st.sampled_from([1e-3, 2e-3, 5e-3, 1e-2, 2.5e-3]), NUMBERS)
SHORT_TIMES = st.one_of(st.sampled_from([0.05, 0.1, 0.2]), NUMBERS)


def _optional(option: str, values: st.SearchStrategy) -> st.SearchStrategy:
    return st.one_of(st.just([]), values.map(lambda v: [option, _number_text(v)]))


def _check_outcome(done: subprocess.CompletedProcess, wrote_result: bool) -> None:
    assert "Traceback" not in done.stderr, done.stderr
    if done.returncode == 0:
        assert wrote_result, done.stdout
    else:
        assert done.returncode in (1, 2), (done.returncode, done.stderr)
        assert done.stderr.count("\n") == 1 and done.stderr.strip(), done.stderr


def _run_cli(args: list[str]) -> tuple[subprocess.CompletedProcess, bool]:
    """Run one example in a fresh folder: the finished process, and whether it wrote its result
    (the CSV of ``run``, results.json of a study or sweep)."""
    folder = Path(tempfile.mkdtemp(prefix="flexcosim-property-"))
    try:
        done = subprocess.run([sys.executable, "-m", "flexcosim", *args,
                               *(["--output", str(folder / "run.csv")] if args[0] == "run"
                                 else ["--out", str(folder / "out"), "--no-plots",
                                       "--workers", "1"])],
                              cwd=REPO_ROOT, capture_output=True, text=True,
                              timeout=EXAMPLE_TIMEOUT)
        result = folder / "run.csv" if args[0] == "run" else folder / "out" / "results.json"
        return done, result.is_file()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def archive(built: Path) -> Path:
    return built / "ssp" / "example1-cf-atsmc.ssp"


STUDY_OPTIONS = st.tuples(
    st.lists(STEPS, min_size=1, max_size=3).map(lambda hs: ["--steps", *map(_number_text, hs)]),
    st.sampled_from([["--stop-time", "0.1"], ["--stop-time", "0.05"]]) | _optional(
        "--stop-time", SHORT_TIMES.filter(lambda v: not (isinstance(v, float) and v > 1))),
    _optional("--transient", NUMBERS),
    _optional("--bound", NUMBERS),
    _optional("--reference-step", STEPS),
    _optional("--controller-steps", STEPS),
    st.sampled_from([[], ["--controller", "nosuch"], ["--plant", "controller"],
                     ["--algorithms", "gauss-seidel"]]),
    st.sampled_from([[], ["--set", "plant.m_tip=0.05"], ["--set", "plant.nosuch=1"],
                     ["--set", "plant.m_tip=abc"], ["--set", "controller.law=2"]]),
)


@_settings(normal_examples=6)
@given(options=STUDY_OPTIONS)
def test_study_options_give_a_result_or_one_line(archive: Path, options: tuple) -> None:
    args = ["study", str(archive)] + [part for group in options for part in group]
    if not any(part == "--stop-time" for part in args):
        args += ["--stop-time", "0.1"]  # the archive's 20 s would make the example slow
    done, wrote = _run_cli(args)
    _check_outcome(done, wrote)


VARIATIONS = st.sampled_from([
    "plant.m_tip=0:0.1", "plant.m_tip=0:1", "plant.n_modes=1:3", "plant.EI=1.5:2.5",
    "step=1e-3,2e-3", "step=0", "plant.nosuch=0:1", "plant.m_tip=1:0", "plant.m_tip=a:b",
    "controller.law=1,2", "plant.m_tip=-1,0.05", "m_tip=0:1", "plant.d_cos=0:1e300",
])

SWEEP_OPTIONS = st.tuples(
    st.lists(VARIATIONS, min_size=1, max_size=3).map(
        lambda vs: [part for v in vs for part in ("--vary", v)]),
    st.one_of(st.integers(-1, 3).map(lambda n: ["--samples", str(n)]),
              st.sampled_from([1, 2, 1000]).map(lambda k: ["--grid", str(k)])),
    _optional("--step", STEPS),
    st.sampled_from([["--stop-time", "0.1"], ["--stop-time", "0.05"]]) | _optional(
        "--stop-time", SHORT_TIMES.filter(lambda v: not (isinstance(v, float) and v > 1))),
    _optional("--transient", NUMBERS),
    _optional("--controller-step", STEPS),
    st.sampled_from([[], ["--seed", "-1"], ["--seed", "7"], ["--algorithm", "jacobi"]]),
)


@_settings(normal_examples=6)
@given(options=SWEEP_OPTIONS)
def test_sweep_options_give_a_result_or_one_line(archive: Path, options: tuple) -> None:
    args = ["sweep", str(archive)] + [part for group in options for part in group]
    if not any(part == "--stop-time" for part in args):
        args += ["--stop-time", "0.1"]
    done, wrote = _run_cli(args)
    _check_outcome(done, wrote)


def _parameters(archive: Path) -> list[str]:
    """Every settable parameter of the archive's FMUs, as component.variable."""
    system = read_system(archive)
    return sorted(f"{name}.{variable.name}" for name, component in system.components.items()
                  for variable in fmu_variables(component.fmu).values()
                  if variable.causality == "parameter" and variable.variability != "constant")


PARAMETER_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10, 10).map(str),
    st.sampled_from(["true", "false", "abc", "", "1e400", "-0.0", "0.001"]),
)


def _parameter_settings(archive: Path, data: st.DataObject) -> list[str]:
    names = data.draw(st.lists(st.sampled_from(_parameters(archive)), min_size=1, max_size=3,
                               unique=True))
    return [part for name in names for part in ("--set", f"{name}={data.draw(PARAMETER_VALUES)}")]


@_settings(normal_examples=6)
@given(data=st.data())
def test_fmu_parameters_through_run_give_a_result_or_one_line(archive: Path,
                                                             data: st.DataObject) -> None:
    done, wrote = _run_cli(["run", str(archive), "--stop-time", "0.05",
                            *_parameter_settings(archive, data)])
    _check_outcome(done, wrote)


@_settings(normal_examples=4)
@given(data=st.data())
def test_fmu_parameters_through_study_give_a_result_or_one_line(archive: Path,
                                                               data: st.DataObject) -> None:
    done, wrote = _run_cli(["study", str(archive), "--steps", "1e-2", "--algorithms",
                            "gauss-seidel", "--stop-time", "0.05",
                            *_parameter_settings(archive, data)])
    _check_outcome(done, wrote)
