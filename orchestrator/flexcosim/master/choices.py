"""The master's named choices, one registry each: coupling schemes and stepping loops.

A module of its own, with no imports, so that the command line offers them without loading
the master (docs/cosimulation.md, "Coupling schemes").
"""

#: the coupling schemes of the master, the one registry (docs/cosimulation.md)
ALGORITHMS = ("jacobi", "gauss-seidel")
#: The scheme of every run that names none: the exact sampled-data loop (docs/cosimulation.md).
DEFAULT_ALGORITHM = "gauss-seidel"
#: the master's stepping loops: "auto" (compiled where a C compiler is), the Python loop
#: (flexcosim.master.stepping), the compiled core (flexcosim.master.compiled_core)
CORES = ("auto", "python", "compiled")
