"""A pythonfmu slave that does nothing: the FMI call overhead alone, for the benchmarks.

One Real input and one Real output, like one value of the plant's interface, and a doStep
that does no work. Built by benchmarks/bench_plant.py into a temporary folder.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class FlexcosimNullSlave(Fmi2Slave):
    """No equations: a doStep costs only the FMI and pythonfmu layers."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
