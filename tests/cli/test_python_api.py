"""The Python API (flexcosim.api, installed as ``flexcosim``): the examples of
docs/python-api.md run as they are written, as plain scripts; the functions are typed, refuse
what the command line refuses with the same one-line message, and run from several threads."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import flexcosim

REPO_ROOT = Path(__file__).resolve().parents[2]
PAGE = REPO_ROOT / "docs" / "python-api.md"


def _examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)


def test_the_page_has_examples() -> None:
    examples = _examples()
    assert len(examples) >= 9 and all(e.startswith(("import", "from")) for e in examples)


@pytest.mark.parametrize("number", range(1, len(_examples()) + 1))
def test_the_examples_of_docs_python_api_run_as_plain_scripts(built: Path, tmp_path: Path,
                                                              number: int) -> None:
    """Each example as it is written, a script of its own run by a Python process of its own
    (no ``if __name__ == "__main__":``), from a folder whose build/ is the build; it writes
    nothing there."""
    (tmp_path / "build").symlink_to(built.resolve(), target_is_directory=True)
    script = tmp_path / f"example{number}.py"
    script.write_text(_examples()[number - 1])
    done = subprocess.run([sys.executable, script.name], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build", script.name]


def _cli_run(archive: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive),
                           "--output", "/dev/null.csv", *options], capture_output=True, text=True)


def test_a_refusal_is_the_command_lines_line(built: Path) -> None:
    archive = built / "ssp" / "example1-cf-atsmc.ssp"
    cli = _cli_run(archive, "--set", "plant.m_tip=-1")
    assert cli.returncode == 1
    with pytest.raises(flexcosim.FlexcosimError) as refusal:
        flexcosim.run(archive, set={"plant.m_tip": -1})
    assert str(refusal.value) == cli.stderr.strip()


def test_a_failed_run_returns_its_rows_and_the_command_lines_message(built: Path,
                                                                      tmp_path: Path) -> None:
    """tau_min = 11 > tau_max passes --set's range check and fails in the FMU."""
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    cli = subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive),
                          "--stop-time", "0.5", "--set", "plant.tau_min=11",
                          "--output", str(tmp_path / "cli.csv")], capture_output=True, text=True)
    result = flexcosim.run(archive, stop_time=0.5, set={"plant.tau_min": 11})
    assert cli.returncode == 1 and not result.ok
    rows = f"(the {len(result.data)} rows recorded up to then are in {tmp_path / 'cli.csv'})"
    assert cli.stderr.strip().splitlines()[-1] == f"flexcosim run: error: {result.error} {rows}"


def test_unknown_keywords_and_wrong_values_are_refused(built: Path) -> None:
    archive = built / "ssp" / "example1-cf-atsmc.ssp"
    with pytest.raises(TypeError, match="unexpected keyword argument 'stop_tme'"):
        flexcosim.run(archive, stop_tme=1)
    with pytest.raises(flexcosim.FlexcosimError, match="--algorithm: invalid choice"):
        flexcosim.run(archive, algorithm="gauss")


def test_output_keeps_the_rows_in_the_format_of_its_extension(built: Path, tmp_path: Path) -> None:
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    result = flexcosim.run(archive, stop_time=0.2, output=tmp_path / "run.csv")
    from flexcosim.master.result_files import read_result

    kept = read_result(tmp_path / "run.csv")
    assert result.output == tmp_path / "run.csv"
    assert kept.dtype.names == result.data.dtype.names
    assert all((kept[name] == result[name]).all() for name in result.columns)


def test_version() -> None:
    assert re.fullmatch(r"\d+\.\d+\.\d+", flexcosim.__version__)
    done = subprocess.run([sys.executable, "-m", "flexcosim", "--version"], capture_output=True,
                          text=True)
    assert done.returncode == 0 and done.stdout == f"flexcosim {flexcosim.__version__}\n"


# -- the typed library -------------------------------------------------------------------------

def test_the_functions_list_their_parameters_with_defaults_and_types() -> None:
    """Every option of a command is a keyword of its function, with the option's default and
    an annotation, and the keywords are the options' fields (flexcosim.api.library.OPTIONS_OF)."""
    import dataclasses
    import inspect

    from flexcosim.api.library import CALLER_KEYWORDS, OPTIONS_OF

    for function, options in OPTIONS_OF.items():
        parameters = inspect.signature(function).parameters
        assert all(p.annotation is not inspect.Parameter.empty for p in parameters.values())
        keywords = {name for name in parameters if name not in CALLER_KEYWORDS}
        fields = {f.name: f.default for f in dataclasses.fields(options)}
        assert keywords == set(fields), function.__name__
        for name, default in fields.items():
            if parameters[name].default is not inspect.Parameter.empty:
                assert parameters[name].default == default, (function.__name__, name)
        documented = function.__doc__ + (flexcosim.study.__doc__ if "workers" in fields else "")
        assert [name for name in keywords if name not in documented] == [], function.__name__


@pytest.mark.parametrize("keyword, value, expected", [
    ("adaptive", 0, "adaptive=0: expected True or False"),
    ("adaptive", "false", "adaptive='false': expected True or False"),
    ("adaptive", [], "adaptive=[]: expected True or False"),
    ("stop_time", [0.1, 0.3], "stop_time=[0.1, 0.3]: expected a number or None"),
    ("extrapolation", 1.0, "extrapolation=1.0: expected an integer"),
    ("set", "plant.m_tip=0.1", "set='plant.m_tip=0.1': expected a mapping"),
])
def test_a_wrong_type_is_refused_in_one_line(built: Path, keyword: str, value: object,
                                             expected: str) -> None:
    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    with pytest.raises(flexcosim.FlexcosimError) as refusal:
        flexcosim.run(archive, **{"stop_time": 0.01, keyword: value})
    assert str(refusal.value).startswith(f"flexcosim run: error: {expected}")
    assert "\n" not in str(refusal.value)


def test_the_type_check_reads_annotations_as_written() -> None:
    """Unions, lists (a numpy vector too), mappings; a bool is no number, an int is a float."""
    from collections.abc import Mapping, Sequence

    import numpy as np

    from flexcosim.api.checked_types import describe, matches

    assert matches(3, float) and matches(np.float64(0.1), float) and not matches(True, float)
    assert matches(np.int64(2), int) and not matches(2.0, int) and not matches(0, bool)
    assert matches(np.array([1e-3, 2e-3]), Sequence[float]) and not matches("ab", Sequence[str])
    assert matches({"plant.m_tip": 0.1}, Mapping[str, object]) and not matches([1], Mapping[str, int])
    assert matches(None, float | None) and not matches([0.1, 0.3], float | None)
    assert describe(Sequence[float] | None) == "a list of numbers or None"


def test_batch_options_are_typed_too(built: Path) -> None:
    archive = built / "ssp" / "native" / "example1-ladrc.ssp"
    with pytest.raises(flexcosim.FlexcosimError, match=r"^flexcosim study: error: steps=0\.001: "
                                                       r"expected a list of numbers$"):
        flexcosim.study(archive, steps=0.001)
    with pytest.raises(flexcosim.FlexcosimError, match="argument --algorithms: invalid choice"):
        flexcosim.study(archive, steps=[1e-3], algorithms=["gauss"])


def test_four_threads_at_once_give_the_sequential_results(built: Path) -> None:
    """No signal handler, no redirection, no shared state: 4 runs on 4 threads at once, each
    equal to the bit to the same run alone (two archives, both schemes)."""
    from concurrent.futures import ThreadPoolExecutor

    cases = [(built / "ssp" / "native" / "example1-cf-atsmc.ssp", "jacobi"),
             (built / "ssp" / "native" / "example1-cf-atsmc.ssp", "gauss-seidel"),
             (built / "ssp" / "example1-ladrc.ssp", "jacobi"),
             (built / "ssp" / "example1-ladrc.ssp", "gauss-seidel")]

    def one(case: tuple[Path, str]) -> flexcosim.RunResult:
        return flexcosim.run(case[0], stop_time=0.3, algorithm=case[1])

    alone = [one(case) for case in cases]
    with ThreadPoolExecutor(max_workers=4) as pool:
        together = list(pool.map(one, cases))
    for a, b in zip(alone, together):
        assert a.ok and b.ok and a.columns == b.columns and len(a.data) == 301
        assert a.data.tobytes() == b.data.tobytes()


def test_a_stop_event_ends_a_run_at_the_next_step(built: Path) -> None:
    import threading

    stop = threading.Event()
    stop.set()
    result = flexcosim.run(built / "ssp" / "native" / "example1-cf-atsmc.ssp", stop_time=1.0,
                           stop=stop)
    assert not result.ok and result.interrupted and 1 < len(result.data) < 1001
    assert result.error is None


def test_to_pandas_gives_the_same_columns(built: Path) -> None:
    pandas = pytest.importorskip("pandas")
    result = flexcosim.run(built / "ssp" / "native" / "example1-cf-atsmc.ssp", stop_time=0.01)
    frame = result.to_pandas()
    assert isinstance(frame, pandas.DataFrame) and list(frame.columns) == result.columns
    assert (frame["plant.theta"].to_numpy() == result["plant.theta"]).all()


def test_build_is_a_deprecated_name_of_build_fmus() -> None:
    import inspect

    assert inspect.signature(flexcosim.build) == inspect.signature(flexcosim.build_fmus)
    with pytest.warns(DeprecationWarning, match="build_fmus"), \
            pytest.raises(flexcosim.FlexcosimError, match="out=3: expected a text or a path"):
        flexcosim.build(out=3)


def test_a_stop_event_ends_a_batch_with_one_line(built: Path, tmp_path: Path) -> None:
    import threading

    stop = threading.Event()
    stop.set()
    with pytest.raises(flexcosim.FlexcosimError, match=r"^flexcosim study: error: stopped by the "
                                                       r"caller: the finished runs are kept in "):
        flexcosim.study(built / "ssp" / "native" / "example1-ladrc.ssp", steps=[2e-3],
                        algorithms=["jacobi"], stop_time=0.2, workers=1, out=tmp_path / "out",
                        stop=stop)


def test_a_study_runs_from_a_thread_that_is_not_the_main_one(built: Path) -> None:
    import threading

    found: dict = {}

    def study() -> None:
        found["runs"] = flexcosim.study(built / "ssp" / "native" / "example1-ladrc.ssp",
                                        steps=[4e-3], algorithms=["jacobi"], stop_time=0.2,
                                        workers=1).runs

    thread = threading.Thread(target=study)
    thread.start()
    thread.join(timeout=300)
    assert [run.get("failure") for run in found["runs"]] == [None]  # one step, one scheme


def test_the_command_line_parses_into_the_librarys_options() -> None:
    """Every option of a command is a field of its options' dataclass, with the same default
    (the argparse namespace of ``flexcosim COMMAND`` becomes the same object)."""
    import dataclasses

    from flexcosim.api import options as typed
    from flexcosim.cli import reference
    from flexcosim.cli.main import make_parser

    classes = {"run": typed.RunOptions, "study": typed.StudyOptions, "sweep": typed.SweepOptions,
               "robustness": typed.RobustnessOptions, "stability": typed.StabilityOptions,
               "build": typed.BuildOptions}
    cli_only = {"help", "ssp", "verbose"}  # the archive is a positional; verbose prints
    for name, (_, command) in reference._subcommands(make_parser()).items():
        if name not in classes:
            continue
        fields = {f.name: f.default for f in dataclasses.fields(classes[name])}
        for action in command._actions:
            if action.dest in cli_only:
                continue
            assert action.dest in fields, (name, action.dest)
            default = action.default if not isinstance(action.default, list) else tuple(action.default)
            assert action.required or fields[action.dest] == default, (name, action.dest)
        dests = {action.dest for action in command._actions}
        assert set(fields) <= dests, (name, set(fields) - dests)
