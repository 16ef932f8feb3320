"""Run one of our .ssp archives in libcosim (libcosimpy): fixed step, or ecco on its power bonds.

Helpers of tests/master/test_adaptive.py and benchmarks/bench_work_precision.py. libcosim's own SSP
reader knows the fixed-step algorithm only (it reads no power bonds), so for ecco the
execution is put together here from the archive as our reader sees it: one local slave per
component (the archive's FMUs, unpacked), every connection, every parameter binding as an
initial value, and each power bond of the archive's OSP annotation handed to
``CosimAlgorithm.add_power_bond`` (side a: the port's flow as the "output" and its effort
as the "input", as the quarter-truck example of libcosim pairs a velocity with a force).
Every step (``execution.step()``) is counted: a macro step of libcosim steps every FMU once.
"""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class LibcosimRun:
    """Times (s), the recorded variables per row, macro steps and FMU doSteps."""

    time: np.ndarray
    values: dict[str, np.ndarray]
    macro_steps: int
    do_steps: int


def _execution_from_archive(archive: Path, algorithm, folder: Path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    from flexcosim.system.ssp import read_system

    with zipfile.ZipFile(archive) as zf:
        zf.extractall(folder)
    system = read_system(archive)
    execution = CosimExecution.from_algorithm(algorithm)
    index, variables = {}, {}
    for name, component in system.components.items():
        fmu = folder / "resources" / Path(component.fmu).name
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name=name))
        variables[name] = {v.name.decode(): v for v in execution.slave_variables(index[name])}
    for c in system.connections:
        status = execution.connect_real_variables(
            index[c.start_component], variables[c.start_component][c.start_variable].reference,
            index[c.end_component], variables[c.end_component][c.end_variable].reference)
        assert status == 0, f"libcosim refused the connection {c}"
    for name, component in system.components.items():
        for parameter, value in component.parameters.items():
            variable = variables[name][parameter]
            if isinstance(value, bool):
                execution.boolean_initial_value(index[name], variable.reference, value)
            elif isinstance(value, int):
                execution.integer_initial_value(index[name], variable.reference, value)
            elif isinstance(value, float):
                execution.real_initial_value(index[name], variable.reference, value)
    return system, execution, index, variables


def _steps(execution, index, variables, record: list[str], stop_time: float, fmus: int):
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    readers = []
    for reference in record:
        component, variable = reference.split(".")
        readers.append((index[component], variables[component][variable].reference))
    times, rows = [], []
    stop_ns = round(stop_time * 1e9)
    while execution.status().current_time < stop_ns:
        assert execution.step(), "libcosim: the step failed"
        times.append(execution.status().current_time * 1e-9)
        rows.append([observer.last_real_values(slave, [ref])[0] for slave, ref in readers])
    values = np.array(rows)
    return LibcosimRun(np.array(times), {r: values[:, j] for j, r in enumerate(record)},
                       len(times), len(times) * fmus)


def run_fixed(archive: Path, step: float, stop_time: float, record: list[str]) -> LibcosimRun:
    """libcosim's fixed-step algorithm (Jacobi) at ``step``, from the archive itself."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive), step_size=round(step * 1e9))
    names = {execution.slave_index_from_instance_name(n): n for n in ("reference", "controller", "plant")}
    index = {n: i for i, n in names.items()}
    variables = {n: {v.name.decode(): v for v in execution.slave_variables(i)} for n, i in index.items()}
    return _steps(execution, index, variables, record, stop_time, len(index))


def run_ecco(archive: Path, stop_time: float, record: list[str], rtol: float = 1e-4,
             atol: float = 1e-4, initial_step: float = 1e-3, min_step: float = 1e-6,
             max_step: float = 0.1) -> LibcosimRun:
    """libcosim's ecco on the archive's power bonds; the PI gains and limits of libcosim's
    quarter-truck example (safety 0.99, kP 0.2, kI 0.15, change rate 0.2 ... 1.5)."""
    from libcosimpy.CosimAlgorithm import CosimAlgorithm, EccoParams
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    params = EccoParams(safety_factor=0.99, step_size=initial_step, min_step_size=min_step,
                        max_step_size=max_step, min_change_rate=0.2, max_change_rate=1.5,
                        abs_tolerance=atol, rel_tolerance=rtol, p_gain=0.2, i_gain=0.15)
    algorithm = CosimAlgorithm.create_ecco_algorithm(params)
    with tempfile.TemporaryDirectory(prefix="flexcosim_ecco_") as folder:
        system, execution, index, variables = _execution_from_archive(archive, algorithm, Path(folder))
        if not system.power_bonds:
            raise ValueError(f"{archive}: no power bond in its OSP annotation; ecco needs one")
        for bond in system.power_bonds:
            a, b = bond.ports
            status = algorithm.add_power_bond(
                index[a.component], variables[a.component][a.flow].reference,
                variables[a.component][a.effort].reference,
                index[b.component], variables[b.component][b.flow].reference,
                variables[b.component][b.effort].reference)
            assert status == 0, f"libcosim refused the power bond {bond.name}"
        return _steps(execution, index, variables, record, stop_time, len(index))
