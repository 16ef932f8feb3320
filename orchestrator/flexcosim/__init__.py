"""flexcosim: co-simulation of a flexible-link robot with the NESO-ATSMC controller.

The public Python API (docs/python-api.md): ``build``, ``load``, ``run``, ``study``, ``sweep``
and ``robustness`` take the options of the commands of the same names. The sub-packages are
the rooms of the house (docs/architecture.md): ``system`` (the system model and SSP),
``master`` (one co-simulation run), ``build`` (FMUs and archives), ``runs`` (runs as data and
their execution), ``analysis`` (measures on recorded arrays), ``studies`` (step-size studies,
sweeps, robustness maps), ``paper`` (the paper's examples), ``figures`` and ``cli``.

The API is imported on first use, so that ``flexcosim.cli`` starts without it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

__version__ = "0.1.0"

__all__ = ["FlexcosimError", "RunResult", "__version__", "build", "load", "robustness", "run",
           "study", "sweep"]

if TYPE_CHECKING:
    from flexcosim.api import FlexcosimError, RunResult, build, load, robustness, run, study, sweep


def __getattr__(name: str) -> object:
    """The API's names, imported from flexcosim.api when first asked for."""
    if name in __all__:
        # deferred: the API loads the commands' machinery, which flexcosim.cli does not need
        from flexcosim import api

        return getattr(api, name)
    raise AttributeError(f"module 'flexcosim' has no attribute {name!r}")
