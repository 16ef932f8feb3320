"""flexcosim: co-simulation of a flexible-link robot with the NESO-ATSMC controller.

The public Python API (docs/python-api.md, the sub-package ``api``): ``open`` (a session
stepped from Python), ``load``, ``run``,
``study``, ``sweep``, ``robustness``, ``stability`` and ``build_fmus`` take typed keyword
parameters, one per option of the command of the same name. The sub-packages are the rooms of
the house (docs/architecture.md): ``system`` (the system model and SSP), ``master`` (one
co-simulation run), ``packaging`` (FMUs and archives), ``runs`` (runs as data and their
execution), ``analysis`` (measures on recorded arrays), ``studies`` (step-size studies,
sweeps, robustness maps), ``paper`` (the paper's examples), ``figures``, ``api`` (the library)
and ``cli`` (the command line, written on it).

The API's names are imported on first use, so that ``import flexcosim`` does no work.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

__version__ = "0.1.0"

__all__ = ["BuildOptions", "FlexcosimError", "RobustnessOptions", "RunOptions", "RunResult",
           "Session", "SessionState", "StabilityOptions", "StudyOptions", "SweepOptions",
           "__version__", "build", "build_fmus", "load", "robustness", "run", "stability", "study",
           "sweep"]
#: the API's names: __all__ and ``open``, which ``from flexcosim import *`` leaves out (it
#: would hide the built-in open of the importing module)
_API_NAMES = (*__all__, "open")

if TYPE_CHECKING:
    from flexcosim.api import (
        BuildOptions,
        FlexcosimError,
        RobustnessOptions,
        RunOptions,
        RunResult,
        Session,
        SessionState,
        StabilityOptions,
        StudyOptions,
        SweepOptions,
        build,
        build_fmus,
        load,
        open,  # noqa: F401 (a name of the API, not in __all__)
        robustness,
        run,
        stability,
        study,
        sweep,
    )


def __getattr__(name: str) -> object:
    """The API's names, imported from flexcosim.api when first asked for."""
    if name in _API_NAMES:
        # deferred: ``import flexcosim`` does no work until a name of the API is asked for
        from flexcosim import api

        return getattr(api, name)
    raise AttributeError(f"module 'flexcosim' has no attribute {name!r}")
