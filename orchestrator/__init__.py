"""flexcosim: co-simulation of a flexible-link manipulator with the NESO-ATSMC controller.

The orchestrator package holds everything outside the FMUs: the build of the FMUs and .ssp
archives, the system model, the SSP reader, the master algorithms, the recorder, studies,
plotting and the command line.
"""

__version__ = "0.1.0"
