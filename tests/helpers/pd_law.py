"""A PD law on the hub angle for the bring-your-own-controller tests, in one class that is
both the in-process component (an object with ``do_step`` and attributes named as the
archive's controller connectors) and the model of tests/helpers/pd_controller_fmu.py, so
that the FMU and the object run the same code on the same numbers.

u = -(gain_p (y - r) + gain_d (dy - dr)), with dy the backward difference of y over the step (none
at the first step); u and e = y - r are computed in ``do_step`` from the inputs held over the
step and held until the next (a sampled-data controller, as NesoAtsmcController's: no
output depends directly on an input). The gains' names are none of NesoAtsmcController's, so
that the archive's values for it are all dropped.
"""

from __future__ import annotations


class PdLaw:
    """The PD controller: inputs y, r, dr, ddr, tau_applied; outputs u, e."""

    def __init__(self, gain_p: float = 30.0, gain_d: float = 3.0) -> None:
        self.gain_p, self.gain_d = gain_p, gain_d
        self.y = self.r = self.dr = self.ddr = self.tau_applied = 0.0
        self.u = self.e = 0.0
        self.y_previous: float | None = None

    def do_step(self, t: float, h: float) -> bool:
        dy = self.dr if self.y_previous is None else (self.y - self.y_previous) / h
        self.e = self.y - self.r
        self.u = -(self.gain_p * self.e + self.gain_d * (dy - self.dr))
        self.y_previous = self.y
        return True
