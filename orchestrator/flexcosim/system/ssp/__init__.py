"""SSP 1.0 systems (System Structure and Parameterization): read, write and validate.

SSP is the project's public exchange format: any SSP tool (libcosim, ecos, FMPy) loads the
archives flexcosim builds, and flexcosim's master loads archives written by others. What is
supported, what is refused (and why) and the annotations used are in docs/cosimulation.md.
Every problem is an :class:`SspError` whose message is one line naming the file
(``ARCHIVE!/MEMBER`` inside an archive), the line and the problem.

- :func:`read_system`: an ``.ssp`` archive, an unpacked folder or an ``.ssd`` file into an
  flexcosim.system.model.System, schema-validated and checked against the FMUs;
- :func:`write_ssd` / :func:`write_ssp`: a system as a valid SystemStructure.ssd or as a
  self-contained ``.ssp`` archive (FMUs copied into ``resources/``);
- :func:`validate_ssp`: check a file without building a System for the caller;
- :func:`read_ssv` / :func:`write_ssv`: a single parameter set (``.ssv``);
- :func:`check_against_fmus`: a System (for instance after overrides) against its FMUs;
- :func:`fmu_variables`: what an FMU's modelDescription.xml declares, by variable name.

Modules: xmltools (namespaces, parsing, schemas), archive (locating and extracting),
validation (checks against the FMUs), reading, writing.
"""

from flexcosim.system.ssp.archive import default_cache_dir
from flexcosim.system.ssp.reading import read_ssv, read_system, validate_ssp
from flexcosim.system.ssp.validation import FmuVariable, check_against_fmus, fmu_variables
from flexcosim.system.ssp.writing import write_ssd, write_ssp, write_ssv
from flexcosim.system.ssp.xmltools import (
    DEFAULT_PARAMETER_SET,
    FLEXCOSIM_NAMESPACE,
    MULTIRATE_ANNOTATION,
    OSP_ANNOTATION,
    OSP_NAMESPACE,
    SSC_NS,
    SSD_NS,
    SSV_NS,
    SspError,
)

__all__ = [
    "DEFAULT_PARAMETER_SET",
    "FLEXCOSIM_NAMESPACE",
    "MULTIRATE_ANNOTATION",
    "OSP_ANNOTATION",
    "OSP_NAMESPACE",
    "SSC_NS",
    "SSD_NS",
    "SSV_NS",
    "FmuVariable",
    "SspError",
    "check_against_fmus",
    "default_cache_dir",
    "fmu_variables",
    "read_ssv",
    "read_system",
    "validate_ssp",
    "write_ssd",
    "write_ssp",
    "write_ssv",
]
