"""Half of a harmonic oscillator split across two FMUs (built by tests/helpers/analytic_fmus.py).

theta' = velocity, with the input held across each step: theta(t + h) = theta(t) + h velocity,
exact for a held input, so that a co-simulation of this FMU with
tests/helpers/oscillator_velocity_fmu.py (velocity' = -omega^2 theta) has no error but the coupling's:
under a zero-order hold it is explicit Euler (order 1), with the master's extrapolation of
order K the Adams-Bashforth method of order K + 1 (docs/cosimulation.md#input-extrapolation).
Outputs: theta, dtheta (= the input: theta's derivative), tip_deflection (0: a rigid link, so
that the study's plant signals exist) and r = theta0 cos(omega t), the exact solution.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class FlexcosimTestPosition(Fmi2Slave):
    """theta' = velocity from theta(0) = theta0; r = theta0 cos(omega t)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.omega = 2.0 * math.pi
        self.theta0 = 1.0
        self.velocity = 0.0
        self.theta = 1.0
        self.dtheta = 0.0
        self.tip_deflection = 0.0
        self.r = 1.0
        for name in ("omega", "theta0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("velocity", causality=Fmi2Causality.input))
        for name in ("theta", "dtheta", "tip_deflection", "r"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        getter=lambda n=name: self._output(n)))
        self.now = 0.0

    def _output(self, name):
        if name == "dtheta":
            return self.velocity
        if name == "r":
            return self.theta0 * math.cos(self.omega * self.now)
        return getattr(self, name)

    def exit_initialization_mode(self):
        self.theta = self.theta0

    def do_step(self, current_time, step_size):
        self.theta = self.theta + step_size * self.velocity
        self.now = current_time + step_size
        return True
