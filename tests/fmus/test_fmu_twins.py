"""The pythonfmu and the native build of each FMU answer the same FMI calls alike.

The same call sequence (tests/helpers/fmu_twins.py, through FMPy's FMU2Slave, each build in a child
process) must give the same status of every call, the same log lines (loggingOn and the
categories respected, one line per refusal, none of pythonfmu's own after it) and the same
values, on both builds (docs/hosting.md#misuse-and-errors). Where the two cannot say the same
words (why a state is not this FMU's: JSON against bytes), the line must still start alike.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import other_tools as tools
import pytest
from fmu_twins import SCENARIOS, run_scenarios

MODELS = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator", "SensorModel")
OTHER = {"FlexibleLinkPlant": "ReferenceGenerator", "NesoAtsmcController": "FlexibleLinkPlant",
         "ReferenceGenerator": "NesoAtsmcController", "SensorModel": "FlexibleLinkPlant"}


def _applies(scenario: str, name: str) -> bool:
    """The failed step needs the plant's tau_ext; the native plant has Model Exchange too."""
    return {"a failed step": name == "FlexibleLinkPlant",
            "co-simulation only": name != "FlexibleLinkPlant"}.get(scenario, True)


@pytest.fixture(scope="module")
def twin_reports(built: Path) -> tuple[dict, dict]:
    """The reports of both builds (pythonfmu, native), one child process each, over every
    scenario that applies to a model."""
    native = built / "fmus" / "native"
    if not native.is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    return tuple(run_scenarios([
        (folder / f"{name}.fmu", folder / f"{OTHER[name]}.fmu",
         [n for n in SCENARIOS if _applies(n, name)])
        for name in MODELS]) for folder in (built / "fmus", native))


def _reports(twin_reports: tuple[dict, dict], name: str, scenario: str) -> tuple[dict, dict]:
    """The two builds' reports of one scenario of one model: exit status, calls, stderr."""
    return tuple({"exit": r["exit"], "stderr": r["stderr"],
                  "calls": next(calls for path, calls in r["calls"].items()
                                if Path(path).stem == name).get(scenario, [])}
                 for r in twin_reports)


def _error_lines(stderr: str, name: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith(f"{name} '")]


@pytest.mark.parametrize("scenario", ["state into a fresh instance", "call order and setters"])
@pytest.mark.parametrize("name", MODELS)
def test_both_builds_answer_a_call_sequence_alike(twin_reports: tuple[dict, dict], name: str,
                                                  scenario: str) -> None:
    python, native = _reports(twin_reports, name, scenario)
    assert python["exit"] == native["exit"] == 0, (python["stderr"], native["stderr"])
    assert len(python["calls"]) == len(native["calls"]) > 5
    for ours, theirs in zip(python["calls"], native["calls"]):
        assert ours == theirs, f"{name}, {ours[0]}: pythonfmu {ours[1:]}, native {theirs[1:]}"
    logged = [line[2] for _, _, _, lines in python["calls"] for line in lines]
    assert set(logged) <= set(_error_lines(python["stderr"], name))  # pythonfmu prints them too
    # the native glue reports through the logger the host gave (FMI); standard error (of the
    # child, all scenarios) has only the two refusals it could not log: category, logging off
    assert _error_lines(native["stderr"], name) == [
        f"{name} 'twin': doStep at t = 5.0 s: the communication point must be the FMU's current "
        "time t = 0.001 s"] * 2
    calls = {label: (status, values, lines) for label, status, values, lines in python["calls"]}
    if scenario == "state into a fresh instance":
        # The fresh instances continue from the state: the same outputs as the original.
        original = calls["outputs of original"]
        assert original[0] == 0 and original[1]
        assert calls["outputs of fresh"] == calls["outputs of third"] == original
    else:
        refused = [label for label, (status, _, lines) in calls.items() if status == 3]
        assert {"enterInitializationMode again", "setupExperiment in initialisation mode",
                "doStep after terminate", "exitInitializationMode again"} <= set(refused)
        assert all(len(calls[label][2]) == 1 for label in refused
                   if "not logged" not in label and "logging off" not in label)
        assert calls["doStep at another time, not logged"] == (3, None, [])
        assert len(calls["doStep at another time, logged"][2]) == 1
        assert calls["getReal of the good one"][1] != [0.25]  # all or nothing


def test_a_step_failed_half_way_is_refused_alike_until_a_state_is_restored(
        twin_reports: tuple[dict, dict]) -> None:
    python, native = _reports(twin_reports, "FlexibleLinkPlant", "a failed step")
    assert python["exit"] == native["exit"] == 0, (python["stderr"], native["stderr"])
    def cut(report: dict) -> list:  # why the step failed: Python's math error, C's NaN check
        return [[label, status, values, [[*line[:2], line[2].split(" failed: ")[0]]
                                         for line in lines]]
                for label, status, values, lines in report["calls"]]

    assert cut(python) == cut(native)
    calls = {label: (status, values, lines) for label, status, values, lines in python["calls"]}
    assert calls["doStep that overflows"][0] == calls["doStep after the failure"][0] == 3
    assert "doStep refused until fmi2SetFMUstate" in calls["doStep after the failure"][2][0][2]
    assert calls["doStep after restoring"][0] == 0 and calls["outputs of restored"][0] == 0


@pytest.mark.parametrize("name", MODELS)
def test_a_wrong_guid_and_a_second_free_are_answered_alike(twin_reports: tuple[dict, dict],
                                                          name: str) -> None:
    """fmi2Instantiate with another GUID: NULL and one line (logger and standard error), in
    both builds (pythonfmu's binary accepted any); a NULL GUID is taken, as the native glue
    takes it. A second fmi2FreeInstance, and fmi2FreeInstance(NULL) as a host calls it after a
    failed fmi2Instantiate: one line on standard error each, nothing freed (pythonfmu's binary
    aborted the host on the second free). An FMU with co-simulation only refuses Model
    Exchange alike."""
    for scenario in ("GUID and free", "co-simulation only"):
        if not _applies(scenario, name):
            continue
        python, native = _reports(twin_reports, name, scenario)
        assert python["exit"] == native["exit"] == 0, (python["stderr"], native["stderr"])
        assert python["calls"] == native["calls"] and python["calls"], scenario
    calls = {label: (status, shown, lines)
             for label, status, shown, lines in _reports(twin_reports, name, "GUID and free")[0]["calls"]}
    assert calls["instantiate with another GUID"] == (0, "NULL", [[
        3, "logStatusError", f"{name} 'probe': fmi2Instantiate: the GUID does not match this "
        "FMU's modelDescription.xml"]])
    assert calls["instantiate with no GUID"][1] == calls["instantiate with the GUID"][1] == "instance"
    freed = f"{name}: fmi2FreeInstance called with an instance that is freed or not one of this FMU"
    told = [[line for line in report["stderr"].splitlines() if line.startswith(f"{name}: ")]
            for report in twin_reports]
    assert told[0] == told[1] and told[0].count(freed) == 1
    assert f"{name}: fmi2FreeInstance called with no instance (NULL)" in told[0]


def _prefix(line: str) -> str:
    return line.split(" (", 1)[0]


def test_a_wrong_or_freed_state_is_refused_and_never_crashes(twin_reports: tuple[dict, dict]) -> None:
    """Another FMU's state: fmi2Error with one line in both builds (the line starts alike),
    and the instance steps on as if never given it. The native build also refuses NULL, a
    freed state, a second free and to overwrite another FMU's state (pythonfmu's binary
    replaces the host's pointer, and hands the glue a released object: docs/hosting.md)."""
    python, native = _reports(twin_reports, "FlexibleLinkPlant", "wrong and freed states")
    assert python["exit"] == native["exit"] == 0, (python["stderr"], native["stderr"])
    calls = [{label: (status, values, lines) for label, status, values, lines in report["calls"]}
             for report in (python, native)]
    for label in ("setFMUstate with another FMU's state",):
        (status_p, _, lines_p), (status_n, _, lines_n) = (c[label] for c in calls)
        assert status_p == status_n == 3 and len(lines_p) == len(lines_n) == 1
        assert _prefix(lines_p[0][2]) == _prefix(lines_n[0][2])
    native_calls = calls[1]
    for label in ("getFMUstate into another FMU's state", "setFMUstate with a freed state",
                  "freeFMUstate again",
                  "serializedFMUstateSize of NULL", "serializeFMUstate of NULL",
                  "setFMUstate of NULL"):
        assert native_calls[label][0] == 3 and len(native_calls[label][2]) == 1, label
    assert native_calls["another FMU's state still its own"][0] == 0
    assert calls[0]["outputs of after"] == native_calls["outputs of after"]
    assert native_calls["outputs of after"][0] == 0


# -- a C host, in a child process: resources URIs, a wrong GUID, fmi2FreeInstance twice ------

def _probe(program: Path, library: Path, guid: str, uri: str, preload: str | None = None,
           *options: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    if preload:
        env["LD_PRELOAD"] = preload
    return subprocess.run([str(program), "probe", str(library), guid, uri, *options],
                          capture_output=True, text=True, timeout=60, env=env)


def _bad_uris(folder: Path, tmp_path: Path) -> tuple[str, ...]:
    """Resources URIs that are not the unzipped FMU's resources folder."""
    return ("NULL", "", "http://example.com/resources", folder.as_uri(),
            (tmp_path / "missing").as_uri(), "file:relative/resources")


def test_native_fmus_take_any_resources_uri_and_survive_a_second_free(
        built: Path, c_host: Path, tmp_path: Path) -> None:
    """The native FMUs use no resources: every URI (NULL, "", http, the unzip root, a missing
    folder) gives an instance that steps. A second fmi2FreeInstance and a call on the freed
    instance are told in one line each, not a crash; a wrong GUID gives NULL and one line."""
    from fmpy import extract, read_model_description

    fmu = built / "fmus" / "native" / "FlexibleLinkPlant.fmu"
    if not fmu.is_file():
        pytest.skip("no native FMUs: the build found no C compiler")
    md = read_model_description(str(fmu))
    folder = Path(extract(str(fmu), unzipdir=str(tmp_path / "plant")))
    library = folder / "binaries" / "linux64" / "FlexibleLinkPlant.so"
    for uri in ((folder / "resources").as_uri(), *_bad_uris(folder, tmp_path)):
        done = _probe(c_host, library, md.guid, uri)
        assert done.returncode == 0, (uri, done.stderr)
        assert done.stdout.splitlines() == [
            "instantiate: instance", "doStep: 0", "freeInstance: done", "freeInstance again: done",
            "doStep on the freed instance: 3"], uri
        assert done.stderr.splitlines() == [
            "FlexibleLinkPlant: fmi2FreeInstance called with an instance that is freed or not one "
            "of this FMU", "FlexibleLinkPlant: fmi2DoStep called with an instance that is freed or "
            "not one of this FMU"], uri
    done = _probe(c_host, library, "{not-this-fmu}", "NULL")
    assert done.returncode == 0 and done.stdout == "instantiate: NULL\n"
    # the host's logger got the line (it prints it to standard error); the FMU printed nothing
    assert done.stderr.splitlines() == [
        "[probe] logStatusError: FlexibleLinkPlant 'probe': fmi2Instantiate: the GUID does not "
        "match this FMU's modelDescription.xml"]


def test_pythonfmu_fmus_refuse_a_bad_resources_uri_with_one_line(c_host: Path,
                                                                  built: Path,
                                                                  tmp_path: Path) -> None:
    """The pythonfmu binary cannot run without its resources folder: NULL, "", an http URI, the
    unzip root, a missing folder or a relative path give NULL and one line (standard error,
    and the host's logger, which the C host prints there too) instead of a crash; the
    resources folder, as a file: URI or a bare path, gives an instance, which a second
    fmi2FreeInstance leaves alone with one line; a wrong GUID gives NULL and one line."""
    from fmpy import extract, read_model_description

    fmu = built / "fmus" / "ReferenceGenerator.fmu"
    md = read_model_description(str(fmu))
    folder = Path(extract(str(fmu), unzipdir=str(tmp_path / "reference")))
    library = folder / "binaries" / "linux64" / "ReferenceGenerator.so"
    line = ("fmi2Instantiate: fmuResourceLocation is not the file:// URI of the unzipped FMU's "
            "resources folder")
    for uri in _bad_uris(folder, tmp_path):
        done = _probe(c_host, library, md.guid, uri, tools.libpython())
        assert done.returncode == 0 and done.stdout == "instantiate: NULL\n", (uri, done.stderr)
        assert done.stderr.splitlines() == [line, f"[probe] logStatusError: {line}"], uri
    for uri in ((folder / "resources").as_uri(), str(folder / "resources")):
        done = _probe(c_host, library, md.guid, uri, tools.libpython(), "twice")
        assert done.returncode == 0, (uri, done.stderr)
        assert done.stdout == ("instantiate: instance\ndoStep: 0\nfreeInstance: done\n"
                               "freeInstance again: done\n"), uri
        assert done.stderr.splitlines() == ["ReferenceGenerator: fmi2FreeInstance called with an "
                                            "instance that is freed or not one of this FMU"], uri
    # A C host's logger, too, gets the GUID's line once (and standard error), as the native FMUs
    # answer it (test_native_fmus_take_any_resources_uri_and_survive_a_second_free).
    done = _probe(c_host, library, "{not-this-fmu}", (folder / "resources").as_uri(),
                  tools.libpython())
    assert done.returncode == 0 and done.stdout == "instantiate: NULL\n", done.stderr
    guid_line = ("ReferenceGenerator 'probe': fmi2Instantiate: the GUID does not match this FMU's "
                 "modelDescription.xml")
    assert done.stderr.splitlines() == [guid_line, f"[probe] logStatusError: {guid_line}"]
