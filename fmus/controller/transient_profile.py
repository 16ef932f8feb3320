"""A prescribed transient from the controller's start: the law tracks r + p(t) (pure Python).

With ``transient_time`` D > 0 the law does not see the initial error e0 = y - r and the initial
velocity error de0 = x2_hat - r' as an error to remove at once: it tracks the reference plus
the quintic Hermite profile

    p(tau) = e0 H0(tau/D) + de0 D H1(tau/D),   0 <= tau = t - t0 <= D,   p = 0 beyond,
    H0(s) = 1 - 10 s^3 + 15 s^4 - 6 s^5,   H1(s) = s - 6 s^3 + 8 s^4 - 3 s^5,

which starts at (p, p', p'') = (e0, de0, 0), so the law's errors and law 1's surface are zero
at the start (no reaching phase), and ends at (0, 0, 0) at t0 + D, after which the law tracks
r itself, bit for bit as without the profile. A bang-bang removal of a large initial error
excites the link's lightly damped modes and saturates the actuator; they then ring and disturb
the tracking for the rest of a run (docs/robustness.md#the-transient-profile). The profile
starts at the first step, and again at a restart (``restart_innovation``).
"""

from __future__ import annotations

#: The profile's part of the controller state (all floats).
STATE_KEYS: tuple[str, ...] = ("prof_started", "prof_t0", "prof_e0", "prof_de0")


class TransientProfile:
    """p(t) and its two derivatives, added to (r, r', r''); off while ``duration`` is 0."""

    def __init__(self, duration: float) -> None:
        self.duration = duration
        self.reset()

    def reset(self) -> None:
        """Not started (the start, a restart): the next step starts it."""
        self.prof_started = 0.0
        self.prof_t0 = self.prof_e0 = self.prof_de0 = 0.0

    def start(self, t: float, e0: float, de0: float) -> None:
        """Start the profile at t from the errors e0 = y - r, de0 = x2_hat - r'."""
        if self.duration > 0.0 and self.prof_started == 0.0:
            self.prof_started = 1.0
            self.prof_t0, self.prof_e0, self.prof_de0 = t, e0, de0

    def shaped(self, t: float, e0: float, de0: float, r: float, dr: float,
               ddr: float) -> tuple[float, float, float]:
        """(r + p, r' + p', r'' + p'') at t; before the start, as if it started now from
        (e0, de0). Off, or from t0 + D on: (r, r', r'') unchanged."""
        duration = self.duration
        if duration <= 0.0:
            return r, dr, ddr
        t0 = t
        if self.prof_started != 0.0:
            t0, e0, de0 = self.prof_t0, self.prof_e0, self.prof_de0
        s = (t - t0) / duration
        if s >= 1.0:
            return r, dr, ddr
        if s < 0.0:
            s = 0.0
        h0 = 1.0 + s * s * s * (-10.0 + s * (15.0 - 6.0 * s))
        h0_d = s * s * (-30.0 + s * (60.0 - 30.0 * s))
        h0_dd = s * (-60.0 + s * (180.0 - 120.0 * s))
        h1 = s + s * s * s * (-6.0 + s * (8.0 - 3.0 * s))
        h1_d = 1.0 + s * s * (-18.0 + s * (32.0 - 15.0 * s))
        h1_dd = s * (-36.0 + s * (96.0 - 60.0 * s))
        p = e0 * h0 + de0 * duration * h1
        dp = e0 * h0_d / duration + de0 * h1_d
        ddp = (e0 * h0_dd / duration + de0 * h1_dd) / duration
        return r + p, dr + dp, ddr + ddp

    def get_state(self) -> dict[str, float]:
        return {key: getattr(self, key) for key in STATE_KEYS}

    def set_state(self, state: dict[str, float]) -> None:
        for key in STATE_KEYS:
            setattr(self, key, float(state[key]))
