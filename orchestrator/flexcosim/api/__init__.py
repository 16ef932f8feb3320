"""flexcosim's Python API, the library the command line is written on (docs/python-api.md).

``open`` (a session stepped from Python, flexcosim.api.session), ``run``, ``load``,
``study``, ``sweep``, ``robustness``, ``stability`` and ``build_fmus``
(flexcosim.api.library) take typed keyword parameters, one per option of the command of the
same name; the options objects (flexcosim.api.options) are what the command line parses its
arguments into. Refusals and failures raise :class:`FlexcosimError` with the command line's
one-line message.
"""

from __future__ import annotations

from flexcosim.api.errors import FlexcosimError
from flexcosim.api.library import (
    build,
    build_fmus,
    load,
    robustness,
    run,
    stability,
    study,
    sweep,
)
from flexcosim.api.options import (
    BuildOptions,
    RobustnessOptions,
    RunOptions,
    StabilityOptions,
    StudyOptions,
    SweepOptions,
)
from flexcosim.api.running import RunResult
from flexcosim.api.session import Session, SessionState, open

__all__ = ["BuildOptions", "FlexcosimError", "RobustnessOptions", "RunOptions", "RunResult",
           "Session", "SessionState", "StabilityOptions", "StudyOptions", "SweepOptions", "build",
           "build_fmus", "load", "open", "robustness", "run", "stability", "study", "sweep"]
