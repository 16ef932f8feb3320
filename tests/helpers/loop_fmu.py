"""A closed loop in one FMU, built by tests/studies/test_robustness.py: e_{n+1} = (1 - k h) e_n.

The sampled first-order loop x' = u, u = -k x with u held across each step of length h. It
diverges exactly when |1 - k h| > 1, so a robustness map of k has a boundary known in closed
form. Outputs e (the error), u and theta_hat (the gain k, constant: a gain that never drifts).
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class FlexcosimTestLoop(Fmi2Slave):
    """x_{n+1} = (1 - k h) x_n from x(0) = x0."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.x0 = 1.0
        self.e = 1.0
        self.u = -1.0
        self.theta_hat = 1.0
        for name in ("k", "x0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        for name in ("e", "u", "theta_hat"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.e = self.x0
        self.u = -self.k * self.e
        self.theta_hat = self.k

    def do_step(self, current_time, step_size):
        self.e = (1.0 - self.k * step_size) * self.e
        self.u = -self.k * self.e
        return True
