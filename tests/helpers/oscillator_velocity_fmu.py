"""The other half of the split harmonic oscillator (tests/helpers/oscillator_position_fmu.py).

u' = -omega^2 y with the input y held across each step: u(t + h) = u(t) - h omega^2 y, exact
for a held input. Outputs u (the velocity, fed back to the position FMU) and e = y - r with
r = theta0 cos(omega t), the error of the received angle against the exact solution.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class FlexcosimTestVelocity(Fmi2Slave):
    """u' = -omega^2 y from u(0) = u0."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.omega = 2.0 * math.pi
        self.theta0 = 1.0
        self.u0 = 0.0
        self.y = 1.0
        self.u = 0.0
        self.e = 0.0
        for name in ("omega", "theta0", "u0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output))
        self.register_variable(Real("e", causality=Fmi2Causality.output,
                                    getter=lambda: self.y - self.theta0 * math.cos(self.omega * self.now)))
        self.now = 0.0

    def exit_initialization_mode(self):
        self.u = self.u0

    def do_step(self, current_time, step_size):
        self.u = self.u - step_size * self.omega * self.omega * self.y
        self.now = current_time + step_size
        return True
