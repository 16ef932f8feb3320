"""The pythonfmu and the native build of each FMU answer the same FMI calls alike.

The same call sequence (tests/fmu_twins.py, through FMPy's FMU2Slave, each build in a child
process) must give the same status of every call, the same log lines (loggingOn and the
categories respected, one line per refusal, none of pythonfmu's own after it) and the same
values, on both builds (docs/hosting.md#misuse-and-errors). Where the two cannot say the same
words (why a state is not this FMU's: JSON against bytes), the line must still start alike.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fmu_twins import report_of

MODELS = ("FlexibleLinkPlant", "NesoAtsmcController", "ReferenceGenerator")
OTHER = {"FlexibleLinkPlant": "ReferenceGenerator", "NesoAtsmcController": "FlexibleLinkPlant",
         "ReferenceGenerator": "NesoAtsmcController"}


def _reports(built: Path, name: str, scenario: str) -> tuple[dict, dict]:
    native = built / "fmus" / "native"
    if not native.is_dir():
        pytest.skip("no native FMUs: the build found no C compiler")
    return tuple(report_of(folder / f"{name}.fmu", folder / f"{OTHER[name]}.fmu", scenario)
                 for folder in (built / "fmus", native))


def _error_lines(stderr: str, name: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith(f"{name} '")]


@pytest.mark.parametrize("scenario", ["state into a fresh instance", "call order and setters"])
@pytest.mark.parametrize("name", MODELS)
def test_both_builds_answer_a_call_sequence_alike(built: Path, name: str, scenario: str) -> None:
    python, native = _reports(built, name, scenario)
    assert python["exit"] == native["exit"] == 0, (python["stderr"], native["stderr"])
    assert len(python["calls"]) == len(native["calls"]) > 5
    for ours, theirs in zip(python["calls"], native["calls"]):
        assert ours == theirs, f"{name}, {ours[0]}: pythonfmu {ours[1:]}, native {theirs[1:]}"
    assert _error_lines(python["stderr"], name) == _error_lines(native["stderr"], name)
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
        assert calls["getReal of the good one"][1] != [0.25]  # all or nothing


def _prefix(line: str) -> str:
    return line.split(" (", 1)[0]


def test_a_wrong_or_freed_state_is_refused_and_never_crashes(built: Path) -> None:
    """Another FMU's state, a freed one, NULL: fmi2Error with one line in both builds (the
    line starts alike), and the instance steps on as if never given it. The native build also
    refuses to overwrite another FMU's state and to free a state twice (pythonfmu's binary
    replaces the host's pointer and ignores the second free: docs/hosting.md)."""
    python, native = _reports(built, "FlexibleLinkPlant", "wrong and freed states")
    assert python["exit"] == native["exit"] == 0, (python["stderr"], native["stderr"])
    calls = [{label: (status, values, lines) for label, status, values, lines in report["calls"]}
             for report in (python, native)]
    for label in ("setFMUstate with another FMU's state", "setFMUstate with a freed state"):
        (status_p, _, lines_p), (status_n, _, lines_n) = (c[label] for c in calls)
        assert status_p == status_n == 3 and len(lines_p) == len(lines_n) == 1
        assert _prefix(lines_p[0][2]) == _prefix(lines_n[0][2])
    native_calls = calls[1]
    for label in ("getFMUstate into another FMU's state", "freeFMUstate again",
                  "serializedFMUstateSize of NULL", "serializeFMUstate of NULL",
                  "setFMUstate of NULL"):
        assert native_calls[label][0] == 3 and len(native_calls[label][2]) == 1, label
    assert native_calls["another FMU's state still its own"][0] == 0
    assert calls[0]["outputs of after"] == native_calls["outputs of after"]
    assert native_calls["outputs of after"][0] == 0
