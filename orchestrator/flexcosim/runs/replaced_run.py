"""One co-simulation from Python with components of one's own: an archive (or a System) whose
components named in ``replace`` are replaced by other FMUs or in-process Python objects
(flexcosim.system.replacement), run by the master (docs/cosimulation.md#bring-your-own-controller).

Example::

    from pd_law import PdLaw   # any object with do_step(t, h) and the connectors as attributes
    result = run_system("build/ssp/example1-cf-atsmc.ssp", replace={"controller": PdLaw()},
                        stop_time=5.0)
    result.data["plant.theta"]
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from flexcosim.master.choices import DEFAULT_ALGORITHM
from flexcosim.master.execution import Master, RunResult
from flexcosim.master.pacing import RealTimePacer
from flexcosim.system.model import Replacement, System, SystemDefinitionError
from flexcosim.system.replacement import ComponentSource, replace_components


def load_replaced(archive: str | os.PathLike[str] | System,
                  replace: Mapping[str, ComponentSource] | None = None
                  ) -> tuple[System, list[Replacement]]:
    """The system of ``archive`` (read anew; a System is used as it is) with the components of
    ``replace`` replaced, checked (one-line SystemDefinitionError on a misfit)."""
    if isinstance(archive, System):
        system = archive
    else:
        # deferred: the SSP reader only for an archive given by path
        from flexcosim.system.ssp import read_system

        system = read_system(Path(archive))
    return system, replace_components(system, replace or {})


def run_system(archive: str | os.PathLike[str] | System,
               replace: Mapping[str, ComponentSource] | None = None, *,
               stop_time: float | None = None, step_size: float | None = None,
               algorithm: str = DEFAULT_ALGORITHM, core: str = "auto",
               record: list[str] | None = None, output: Path | None = None,
               pacer: RealTimePacer | None = None) -> RunResult:
    """Run ``archive`` with the components of ``replace`` (name -> FMU path or object with
    ``do_step(t, h)``) in place of its own.

    ``stop_time``, ``step_size``: default the archive's DefaultExperiment; ``algorithm``:
    "jacobi" or "gauss-seidel"; ``core``: "auto", "python" or "compiled" (an in-process
    component steps on the Python loop: "auto" chooses it, "compiled" is refused in one
    line); ``record``: the 'component.variable' columns (default every Real output);
    ``output``: a result file the rows go to instead of ``RunResult.data``; ``pacer``: a
    flexcosim.master.pacing.RealTimePacer that paces the run to the wall clock (its
    ``summary()`` afterwards; the Python loop, "compiled" refused in one line).
    """
    if pacer is not None and core == "compiled":
        raise SystemDefinitionError("real-time pacing: the compiled stepping core cannot be paced "
                                    "(it tells no observer); use core 'auto' or 'python'")
    system, _ = load_replaced(archive, replace)
    master = Master(system, step_size=step_size, algorithm=algorithm, record=record, core=core)
    return master.run(stop_time=stop_time, output=output, observers=[pacer] if pacer else [])
