"""flexcosim: co-simulation of a flexible-link robot with the NESO-ATSMC controller.

The public Python API (docs/python-api.md): ``build``, ``load``, ``run``, ``study``, ``sweep``
and ``robustness`` take the options of the commands of the same names. This package is the
folder orchestrator/public installed under the name users write; the machinery it calls is
the ``orchestrator`` package.
"""

from orchestrator import __version__
from orchestrator.api import FlexcosimError, RunResult, build, load, robustness, run, study, sweep

__all__ = ["FlexcosimError", "RunResult", "__version__", "build", "load", "robustness", "run",
           "study", "sweep"]
