"""The archives in OpenModelica's OMSimulator, as they are (docs/hosting.md#omsimulator).

OMSimulator is not installable here from a package: these tests run where it was built from
its sources and ``FLEXCOSIM_OMSIMULATOR`` names its program (install/bin/OMSimulator), and are
skipped otherwise. Each kind of archive (pythonfmu FMUs, native FMUs) is run with its .ssv
bindings changed (theta0 and the reference amplitude, which the FMU copies inside do not start
from), so a run that ignored the bindings would show it; its theta is compared with our
Gauss-Seidel run of the same archive.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

from flexcosim.master.execution import Master
from flexcosim.system.ssp import read_system

OMSIMULATOR = os.environ.get("FLEXCOSIM_OMSIMULATOR", "")
pytestmark = pytest.mark.skipif(
    not (OMSIMULATOR and os.access(OMSIMULATOR, os.X_OK)),
    reason="OMSimulator not available: set FLEXCOSIM_OMSIMULATOR to its program, built from its "
           "sources as docs/hosting.md#omsimulator says")

ARCHIVE = "example1-cf-atsmc.ssp"   # law 2: continuous, so hosts can be compared closely
STOP = 2.0
THETA0, AMPLITUDE = 0.5, 0.5        # the changed bindings (the archive's: 1.0 and 1.0)


def _libpython() -> str:
    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))


def _rebind(source: Path, target: Path) -> Path:
    """A copy of the archive whose plant and reference .ssv give theta0 and the amplitude."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            for suffix, name in (("-plant.ssv", b"theta0"), ("-reference.ssv", b"amplitude")):
                if info.filename.endswith(suffix):
                    data, count = re.subn(rb'(name="' + name + rb'">\s*<ssv:Real value=")[^"]*',
                                          rb"\g<1>0.5", data)
                    assert count == 1, info.filename
            zout.writestr(info, data)
    return target


def _omsimulator(archive: Path, folder: Path) -> dict[str, np.ndarray]:
    result = folder / "oms.csv"
    env = dict(os.environ, LD_PRELOAD=_libpython())   # pythonfmu FMUs in a C++ host
    done = subprocess.run([OMSIMULATOR, str(archive), f"--stopTime={STOP}",
                           f"--resultFile={result.name}", "--stripRoot=true"],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    with result.open() as stream:
        rows = list(csv.reader(stream))
    header = [name.strip().strip('"') for name in rows[0]]
    data = np.array([[float(v) for v in row] for row in rows[1:] if row])
    # two rows per point (before and after its exchange, --emitEvents): keep the last one
    last = np.append(np.diff(data[:, header.index("time")]) > 0.0, True)
    return {name: data[last, i] for i, name in enumerate(header)}


def _column(result: dict[str, np.ndarray], variable: str) -> np.ndarray:
    matches = [name for name in result if name == variable or name.endswith("." + variable)]
    assert len(matches) == 1, f"{variable}: {matches} in {sorted(result)[:20]}"
    return result[matches[0]]


@pytest.mark.parametrize("kind", ["pythonfmu", "native"])
def test_omsimulator_runs_the_archive_with_its_bindings_and_tracks(built: Path, tmp_path: Path,
                                                                    kind: str) -> None:
    folder = built / "ssp" if kind == "pythonfmu" else built / "ssp" / "native"
    if not (folder / ARCHIVE).is_file():
        pytest.skip(f"no {kind} archive in {folder}")
    archive = _rebind(folder / ARCHIVE, tmp_path / ARCHIVE)
    oms = _omsimulator(archive, tmp_path)
    time = _column(oms, "time")
    theta, r = _column(oms, "plant.theta"), _column(oms, "reference.r")
    assert time[0] == 0.0 and time[-1] == pytest.approx(STOP)
    assert theta[0] == THETA0                       # the .ssv binding, not the FMU's start (1.0)
    assert np.max(np.abs(r)) == pytest.approx(AMPLITUDE * np.max(np.abs(np.sin(time))), rel=1e-9)
    ours = Master(read_system(archive), algorithm="gauss-seidel",
                  record=["plant.theta"]).run(stop_time=STOP)
    assert ours.ok
    ours_theta = np.interp(time, ours.data["time"], ours.data["plant.theta"])
    # OMSimulator's oms-ma exchanges as our Gauss-Seidel does (docs/hosting.md#omsimulator);
    # it passes time as a running sum t += h (off by ~1e-13 s after 2,000 steps), which the
    # continuous law 2 carries into theta at about that size; its CSV prints 12 significant
    # digits (%.12g: 5e-13 rad at |theta| <= 1). Measured: 5e-12 rad over 20 s, both kinds.
    # 1e-9 rad leaves a wide margin over both and
    # is far below the 1e-3 rad by which a Jacobi exchange (one step late) or unapplied
    # bindings (theta0 1.0) would differ.
    assert np.max(np.abs(theta - ours_theta)) <= 1e-9
