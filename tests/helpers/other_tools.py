"""Run an .ssp archive in our master, in libcosim, in ecospy and with the ecos command line.

Helpers of tests/hosts/test_other_tools.py and tests/hosts/test_hosts.py. Every runner returns the
trajectories of the requested variables (``component.variable``) on the communication grid
t_k = k h as a ``Trajectories``: ``time`` (k h, computed from the step counter, not the tool's
clock) and one numpy array per variable, row k = the value the tool reports at t_k.

Where each tool samples (measured, see test_other_tools.py):

- our master (jacobi): row k holds the outputs read at t_k *before* the new inputs are set,
  i.e. exactly the values exchanged at t_k;
- libcosim (fixed-step algorithm): the same values; it reports nothing at t = 0 (it
  initialises inside the first step), so its row 0 is NaN;
- ecos (library and command line): after the exchange it sets the inputs and reads every
  output once more, so a direct-feedthrough output (controller.u, plant.tau_applied) is
  reported as recomputed from the new inputs, a value that is not the one exchanged. The
  exchanged u is what the plant received: the plant's input ``plant.tau``.
"""

from __future__ import annotations

import csv
import os
import shutil
import stat
import sys
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

STEP = 1e-3
STEP_NS = 1_000_000
PARAMETER_SET = "default"


@dataclass
class Trajectories:
    """Rows k = 0..n on t_k = k h; ``values[name]`` has NaN where the tool gave nothing."""

    time: np.ndarray
    values: dict[str, np.ndarray]
    info: dict[str, object] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]


def n_steps(stop_time: float, step: float = STEP) -> int:
    n = round(stop_time / step)
    assert abs(n * step - stop_time) < 1e-9, "stop time must be a multiple of the step"
    return n


def libpython() -> str:
    """The libpython to LD_PRELOAD into a non-Python host (docs/hosting.md#what-a-host-must-do)."""
    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))


# --------------------------------------------------------------------------------------------
# Our master
# --------------------------------------------------------------------------------------------

def run_ours(archive: Path, stop_time: float, variables: list[str],
             cache_dir: Path | None = None, algorithm: str = "jacobi") -> Trajectories:
    """Our master on the archive's parameters and base step; Jacobi unless told otherwise."""
    from flexcosim.master.execution import Master
    from flexcosim.system.ssp import read_system

    system = read_system(archive, cache_dir=cache_dir)
    result = Master(system, algorithm=algorithm, record=variables).run(stop_time=stop_time)
    assert result.ok, result.error
    data = result.data
    n = n_steps(stop_time)
    assert len(data) == n + 1
    return Trajectories(np.arange(n + 1) * STEP, {v: np.array(data[v]) for v in variables},
                        {"step_size": result.step_size, "system": system})


# --------------------------------------------------------------------------------------------
# libcosim (libcosimpy)
# --------------------------------------------------------------------------------------------

def run_libcosim(archive: Path, stop_time: float, variables: list[str],
                 parameters: list[str] = ()) -> Trajectories:
    """Run with the step of the archive's OSP annotation (none is given here).

    ``parameters``: further variables (Real or Integer) whose final values go to ``info``.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    components = {v.split(".")[0] for v in [*variables, *parameters]}
    index = {c: execution.slave_index_from_instance_name(c) for c in components}
    refs = {c: {v.name.decode(): v for v in execution.slave_variables(i)} for c, i in index.items()}

    def reader(name: str):
        component, variable = name.split(".")
        slave, var = index[component], refs[component][variable]
        if var.type == 0:  # Real
            return lambda: observer.last_real_values(slave, [var.reference])[0]
        return lambda: observer.last_integer_values(slave, [var.reference])[0]

    readers = [reader(v) for v in variables]
    n = n_steps(stop_time)
    rows = np.full((n + 1, len(variables)), np.nan)
    times = []
    for k in range(1, n + 1):
        assert execution.step(1)
        times.append(execution.status().current_time)
        rows[k] = [read() for read in readers]
    info = {"times_ns": np.array(times, dtype=np.int64),
            "parameters": {p: reader(p)() for p in parameters}}
    return Trajectories(np.arange(n + 1) * STEP, {v: rows[:, j] for j, v in enumerate(variables)},
                        info)


# --------------------------------------------------------------------------------------------
# ecos, as a library (ecospy)
# --------------------------------------------------------------------------------------------

def ecos_name(variable: str) -> str:
    """``plant.theta`` -> ``plant::theta`` (ecos identifiers)."""
    component, name = variable.split(".")
    return f"{component}::{name}"


def run_ecospy(archive: Path, stop_time: float, variables: list[str],
               parameter_set: str | None = PARAMETER_SET, integers: list[str] = (),
               reals: list[str] = ()) -> Trajectories:
    """Run with ecospy; ``integers``/``reals``: values read after init, into ``info``.

    ecospy needs the step explicitly (EcosSimulation(step_size=...)): it does not read the
    OSP annotation. Row 0 is read after init().
    """
    from ecospy import EcosSimulation

    simulation = EcosSimulation(ssp_path=str(archive), step_size=STEP)
    try:
        assert simulation.init(parameter_set=parameter_set)
        names = [ecos_name(v) for v in variables]
        info: dict[str, object] = {
            "parameters": {**{p: simulation.get_integer(ecos_name(p)) for p in integers},
                           **{p: simulation.get_real(ecos_name(p)) for p in reals}}}
        n = n_steps(stop_time)
        rows = np.empty((n + 1, len(variables)))
        rows[0] = [simulation.get_real(name) for name in names]
        for k in range(1, n + 1):
            simulation.step()
            rows[k] = [simulation.get_real(name) for name in names]
        info["final_time"] = simulation.get_time()
        simulation.terminate()
    finally:
        simulation.free()
    return Trajectories(np.arange(n + 1) * STEP, {v: rows[:, j] for j, v in enumerate(variables)},
                        info)


# --------------------------------------------------------------------------------------------
# ecos, the command-line program (a C++ host in its own process)
# --------------------------------------------------------------------------------------------

def ecos_program() -> Path | None:
    """The ecos command line shipped with ecospy: <venv>/Scripts/ecos (sic, on Linux too)."""
    candidates = [Path(sys.prefix) / "Scripts" / "ecos"]
    found = shutil.which("ecos")
    if found:
        candidates.insert(0, Path(found))
    try:
        import ecospy
        candidates.append(Path(ecospy.__file__).parent / "binaries" / "ecos")
    except ImportError:
        pass
    return next((c for c in candidates if c.is_file()), None)


def executable_copy(program: Path, folder: Path) -> Path:
    """ecospy 0.7.2 installs the program without the execute bit (mode 0644): run a copy."""
    if os.access(program, os.X_OK):
        return program
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / program.name
    shutil.copy2(program, copy)
    copy.chmod(copy.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return copy


def write_ecos_csv_config(path: Path, variables: list[str]) -> Path:
    """An ecos CsvConfig (``--csvConfig``) that logs only ``variables``."""
    by_component: dict[str, list[str]] = {}
    for variable in variables:
        component, name = variable.split(".")
        by_component.setdefault(component, []).append(name)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ecos:CsvConfig xmlns:ecos="http://github.com/Ecos-platform/libecos/resources/'
             'schema/CsvConfig.xsd">', "  <ecos:components>"]
    for component, names in by_component.items():
        lines.append(f'    <ecos:component name="{component}">')
        lines += [f'      <ecos:variable name="{name}"/>' for name in names]
        lines.append("    </ecos:component>")
    lines += ["  </ecos:components>", "</ecos:CsvConfig>", ""]
    path.write_text("\n".join(lines))
    return path


def read_ecos_csv(path: Path) -> dict[str, np.ndarray]:
    """ecos's CSV: header ``iterations, time, plant::theta[REAL], ...``, ", " separated,
    values printed by std::to_string (six decimals). Keys: ``iterations``, ``time`` and
    ``component.variable``."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle, skipinitialspace=True))
    header = [h.strip() for h in rows[0]]
    keys = []
    for name in header:
        if "::" in name:
            component, rest = name.split("::", 1)
            name = f"{component}.{rest.split('[', 1)[0]}"
        keys.append(name)
    body = np.array([[float(x) for x in row] for row in rows[1:] if row], dtype=float)
    return {key: body[:, j] for j, key in enumerate(keys)}
