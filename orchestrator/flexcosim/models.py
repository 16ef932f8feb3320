"""The pure model modules of fmus/ (no FMI in them), loaded by path.

They hold the one declaration of every FMU's parameters, laws and rules; the build (the
modelDescriptions, the C configuration), the checks of study axes and the stability
predictions all read them here (docs/architecture.md).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
FMU_SOURCES = REPO_ROOT / "fmus"

#: model -> (folder of fmus/, pure module, its tuples of parameter declarations and then its
#: tuples of cross-parameter rules, each in the order of the FMU adapter)
DECLARATIONS = {
    "FlexibleLinkPlant": ("plant", "flexlink_dynamics", ("PARAMETERS", "INTEGRATOR_PARAMETERS"),
                          ("RULES", "INTEGRATOR_RULES")),
    "NesoAtsmcController": ("controller", "neso_atsmc_laws", ("PARAMETERS",), ("RULES",)),
    "ReferenceGenerator": ("reference", "reference_trajectories", ("PARAMETERS",), ("RULES",)),
    "SensorModel": ("sensor", "sensor_model", ("PARAMETERS",), ("RULES",)),
}


def source_module(folder: str, name: str) -> object:
    """Import a pure module of fmus/<folder> without leaving it (or its imports) in sys.modules.

    The FMUs loaded later in this process import their own copies of these modules.
    """
    before = set(sys.modules)
    paths = [str(FMU_SOURCES / folder), str(FMU_SOURCES / "common")]
    sys.path[:0] = paths
    try:
        return importlib.import_module(name)
    finally:
        del sys.path[:len(paths)]
        for added in set(sys.modules) - before:
            del sys.modules[added]


def cross_rules(model: str) -> list:
    """The CrossRule declarations of the Python model, in the order of its FMU adapter."""
    folder, name, _, rules = DECLARATIONS[model]
    module = source_module(folder, name)
    return [rule for t in rules for rule in getattr(module, t)]


def parameter_declarations(model: str) -> tuple[list, list]:
    """(parameter declarations, [(names, text)] of the cross rules) of the Python model."""
    folder, name, parameter_tuples, _ = DECLARATIONS[model]
    module = source_module(folder, name)
    parameters = [p for t in parameter_tuples for p in getattr(module, t)]
    return parameters, [(rule.names, rule.text) for rule in cross_rules(model)]
