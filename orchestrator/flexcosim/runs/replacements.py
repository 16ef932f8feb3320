"""Replaced components in a batch's runs: each RunSpec carries its replacements (the
component, the FMU path or in-process object, and a digest that enters the run's key), so
that the runs in worker processes replace what the parent checked
(docs/cosimulation.md#bring-your-own-controller).

An FMU's digest is its content hash; an in-process object's the hash of its pickle, the form
it travels to the local worker processes in (an object that cannot be pickled, or whose class
a script's ``__main__`` defines, which the workers never import, is refused in one line).
With a Dask scheduler the FMU's path must be valid on the workers too.
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexcosim.messages import one_line
from flexcosim.runs.setup import SetupError
from flexcosim.runs.store import content_digest
from flexcosim.system.model import System, SystemDefinitionError
from flexcosim.system.replacement import ComponentSource, is_in_process, replace_components


@dataclass(frozen=True)
class ComponentReplacement:
    """One replaced component of a run: what replaces it and the digest that identifies it."""

    component: str
    source: Any      # an FMU's path (str) or an in-process object
    digest: str


def _digest(name: str, source: ComponentSource) -> str:
    if not is_in_process(source):
        return content_digest(Path(source))[:20]
    kind = type(source)
    if kind.__module__ == "__main__":  # flexcosim.runs.executor: workers never import it
        raise SetupError(f"replacing '{name}': a batch's worker processes do not run the "
                         f"script again, so they cannot rebuild a {kind.__name__} object whose "
                         f"class the script defines; define {kind.__name__} in a module of its "
                         "own and import it from there")
    try:
        return "python-" + hashlib.sha256(pickle.dumps(source)).hexdigest()[:20]
    except Exception as error:  # pickle raises several kinds
        raise SetupError(f"replacing '{name}': a batch's worker processes receive the "
                         f"{type(source).__name__} object pickled, and it cannot be "
                         f"({one_line(error)})") from None


def checked_replacements(system: System, replace: Mapping[str, ComponentSource] | None
                         ) -> tuple[ComponentReplacement, ...]:
    """Replace the components of ``replace`` in ``system`` (checked: SetupError, one line)
    and return what the runs' specs carry."""
    if not replace:
        return ()
    try:
        replace_components(system, replace)
    except SystemDefinitionError as error:
        raise SetupError(str(error)) from None
    return tuple(ComponentReplacement(name, source if is_in_process(source)
                                      else str(Path(source).resolve()), _digest(name, source))
                 for name, source in replace.items())


def apply_replacements(system: System, replacements: tuple[ComponentReplacement, ...]) -> None:
    """The spec's replacements applied to a run's freshly read system."""
    if replacements:
        replace_components(system, {r.component: r.source for r in replacements})
