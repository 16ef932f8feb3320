"""The C compiler and the FMI headers: found in one place for every part that compiles C.

The native FMUs (flexcosim.packaging.native, flexcosim.packaging.native_fmi3), the compiled stepping
core (flexcosim.master.compiled_core) and the tests' C host all compile with the system C compiler
(``$CC``, else ``cc``) against FMPy's copy of the FMI 2.0 and 3.0 headers.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def compiler_name() -> str:
    """The compiler asked for: ``$CC``, else ``cc``."""
    return os.environ.get("CC", "cc")


def c_compiler() -> str | None:
    """The path of the C compiler to use, or None if there is none."""
    return shutil.which(compiler_name())


def fmi_headers() -> Path:
    """FMPy's copy of the FMI headers (fmi2Functions.h, fmi3Functions.h and what they include)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"
