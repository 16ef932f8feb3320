"""The FMUs' log messages reach the user formatted, the same text from both builds.

FMI 2.0 (2.1.5) makes a logger's message a printf format with variadic arguments: the native
FMUs pass "%s" and the line, the pythonfmu ones the line itself with a '%' written "%%". Our
master formats them through FMPy's logger proxy (flexcosim/master/fmu_instance.py), so the error line,
the --log file and the records of a map carry the message, never "%s"
(docs/hosting.md#misuse-and-errors).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

#: The message both builds give for Example 1's plant with tau_min above its tau_max of 10.
TAU_MIN_MESSAGE = ("FlexibleLinkPlant 'plant': parameter tau_min = 11 is out of range: "
                   "tau_min < tau_max (tau_max = 10)")

BUILDS = {"pythonfmu": Path("ssp"), "native": Path("ssp", "native")}


def _archive(built: Path, build: str, name: str) -> Path:
    path = built / BUILDS[build] / name
    if not path.is_file():
        pytest.skip(f"no {path} (the build found no C compiler)")
    return path


def _failed_run(built: Path, build: str, folder: Path) -> tuple[str, str]:
    """(the error line, the --log file) of a run the plant refuses at initialisation."""
    folder.mkdir()
    done = subprocess.run(
        [sys.executable, "-m", "flexcosim", "run",
         str(_archive(built, build, "example1-atsmc.ssp")), "--stop-time", "0.5",
         "--set", "plant.tau_min=11", "--output", str(folder / "out.csv"),
         "--log", str(folder / "log.txt")],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    error = [line for line in done.stderr.splitlines() if line.startswith("flexcosim run: error")]
    assert len(error) == 1, done.stderr
    return error[0], (folder / "log.txt").read_text()


def test_both_builds_report_the_fmu_message_in_the_error_line_and_the_log(
        built: Path, tmp_path: Path) -> None:
    lines = {build: _failed_run(built, build, tmp_path / build) for build in BUILDS}
    for error, log in lines.values():
        assert error.startswith("flexcosim run: error: plant: fmi2GetReal failed at t = 0 s: "
                                f"fmi2Error: {TAU_MIN_MESSAGE} (")
        assert f"plant: {TAU_MIN_MESSAGE}\n" in log
        assert "%s" not in error + log
    assert lines["pythonfmu"][0].split(" (the ")[0] == lines["native"][0].split(" (the ")[0]


_PERCENT_SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    from flexcosim.master.fmu_instance import CosimError, FmuCache, FmuInstance
    from flexcosim.system.model import Component

    instance = FmuInstance(Component(sys.argv[2], Path(sys.argv[1])), FmuCache())
    instance.instantiate(0.0, None)
    instance.set_start_value("tau_min", 11.0)
    instance.enter_initialization_mode()
    try:
        instance.exit_initialization_mode()
    except CosimError as error:
        print(error)
""")


@pytest.mark.parametrize("build", BUILDS)
def test_a_percent_sign_in_a_message_is_kept(built: Path, build: str) -> None:
    """An instance named with printf directives: the host's formatting leaves the name as it
    is in both builds (unescaped, "%s" would read an argument that is not there)."""
    fmu = built / "fmus" / ("native" if build == "native" else "") / "FlexibleLinkPlant.fmu"
    if not fmu.is_file():
        pytest.skip(f"no {fmu} (the build found no C compiler)")
    name = "plant 100%s %d%%"
    done = subprocess.run([sys.executable, "-c", _PERCENT_SCRIPT, str(fmu), name], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    expected = TAU_MIN_MESSAGE.replace("'plant'", f"'{name}'")
    assert done.stdout.strip() == (f"{name}: fmi2ExitInitializationMode failed at t = 0 s: "
                                   f"fmi2Error: {expected}")
