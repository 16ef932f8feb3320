"""The one cache folder of flexcosim: extracted archives (``ssp/``), extracted FMUs
(``fmu/``) and the compiled core (``core/``), each named after its content so that processes
share them and a changed input gets a new entry.

``$FLEXCOSIM_CACHE_DIR`` names the folder, else ``$XDG_CACHE_HOME/flexcosim``, else
``~/.cache/flexcosim`` (docs/cosimulation.md, "Caches").
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """The cache folder (not created here)."""
    explicit = os.environ.get("FLEXCOSIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexcosim"


def cache_folder(kind: str) -> Path:
    """The cache subfolder of one kind of entry: "ssp", "fmu" or "core"."""
    return cache_root() / kind
