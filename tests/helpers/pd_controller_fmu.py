"""The PD law of tests/helpers/pd_law.py as a pythonfmu FMU with NesoAtsmcController's
connectors (y, r, dr, ddr, tau_applied in; u, e out) and two parameters, gain_p and gain_d; built by
tests/helpers/byo_fmus.py."""

from pd_law import PdLaw
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PdController(Fmi2Slave):
    """u = -(gain_p (y - r) + gain_d (dy - dr)), sampled at each step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.law = PdLaw()
        for name in ("gain_p", "gain_d"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable,
                                        getter=lambda n=name: getattr(self.law, n),
                                        setter=lambda v, n=name: setattr(self.law, n, v)))
        for name in ("y", "r", "dr", "ddr", "tau_applied"):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        getter=lambda n=name: getattr(self.law, n),
                                        setter=lambda v, n=name: setattr(self.law, n, v)))
        for name in ("u", "e"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        getter=lambda n=name: getattr(self.law, n)))

    def do_step(self, current_time, step_size):
        return self.law.do_step(current_time, step_size)
