"""Which command a received tau_applied answers, whatever the host's coupling (pure Python).

The controller cannot know its host's scheme. Under Gauss-Seidel the measured torque it
receives at a doStep is the plant's answer to the command of this step; under Jacobi
(libcosim, ecos, FMPy's simulate_ssp) it answers the command of the step before, and that
command is the one the controller's outputs gave from the previous inputs (a Jacobi host
reads the outputs before it sets the new inputs). So at every step the controller forms two
candidates, ``command`` (its outputs at this step's inputs) and ``stale`` (its outputs at the
previous step's inputs, which is what a Jacobi host exchanged), and pairs the received torque
with the first candidate of this step or of the last one that it equals: an actuator that does
not saturate passes the command unchanged. The pairing (delay 0 or 1, which candidate) is
kept while the torque saturates and matches nothing; until a first match it is unknown and the
safeguards that need it stand aside (the observer takes the command, as in the paper).
Design and sources: docs/robustness.md#pairing-the-measured-torque.
"""

from __future__ import annotations

UNKNOWN = -1.0
#: Relative tolerance of a match (and of the anti-windup's saturation test).
MATCH_TOLERANCE = 1e-9

#: The pairing's part of the controller state (all floats).
STATE_KEYS: tuple[str, ...] = (
    "pair_delay", "pair_slot", "pair_has_prev", "pair_prev_command", "pair_prev_stale",
    "pair_prev_y", "pair_prev_r", "pair_prev_dr", "pair_prev_ddr", "pair_prev_gap",
)


def matches(tau: float, u: float) -> bool:
    """tau equals the command u up to MATCH_TOLERANCE (relative, at least absolute)."""
    scale = abs(u) if abs(u) > 1.0 else 1.0
    return abs(u - tau) <= MATCH_TOLERANCE * scale


class TorquePairing:
    """The pairing state: ``delay`` (UNKNOWN, 0 or 1), ``slot`` (0 command, 1 stale), the
    previous step's candidates and inputs, and the gap u - tau of the step last paired."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """No evidence yet (the start, a restart)."""
        self.pair_delay = UNKNOWN
        self.pair_slot = 0.0
        self.pair_has_prev = 0.0
        self.pair_prev_command = self.pair_prev_stale = 0.0
        self.pair_prev_y = self.pair_prev_r = self.pair_prev_dr = self.pair_prev_ddr = 0.0
        self.pair_prev_gap = 0.0

    def previous_inputs(self) -> tuple[float, float, float, float] | None:
        """(y, r, dr, ddr) of the previous step, None at the start."""
        if self.pair_has_prev == 0.0:
            return None
        return (self.pair_prev_y, self.pair_prev_r, self.pair_prev_dr, self.pair_prev_ddr)

    def _candidate(self, delay: float, slot: float, command: float, stale: float) -> float:
        if delay == 0.0:
            return command if slot == 0.0 else stale
        return self.pair_prev_command if slot == 0.0 else self.pair_prev_stale

    def observe(self, tau: float, command: float, stale: float) -> float:
        """Pair tau with a candidate (the current pairing first); return the gap u - tau of
        the paired command (0 while unknown or unsaturated)."""
        order = [(self.pair_delay, self.pair_slot)] if self.pair_delay != UNKNOWN else []
        order += [(0.0, 0.0), (0.0, 1.0)]
        if self.pair_has_prev != 0.0:
            order += [(1.0, 0.0), (1.0, 1.0)]
        for delay, slot in order:
            if matches(tau, self._candidate(delay, slot, command, stale)):
                self.pair_delay, self.pair_slot = delay, slot
                break
        if self.pair_delay == UNKNOWN:
            return 0.0
        if self.pair_delay == 1.0 and self.pair_has_prev == 0.0:
            return 0.0
        u = self._candidate(self.pair_delay, self.pair_slot, command, stale)
        gap = 0.0 if matches(tau, u) else u - tau
        self.pair_prev_gap = gap
        return gap

    def forward_guess(self, tau: float, command: float, stale: float) -> float:
        """Delay 1: the torque the plant applies across this step, as far as known: the paired
        candidate, held at the last delivered torque while that saturated in its direction."""
        guess = command if self.pair_slot == 0.0 else stale
        gap = self.pair_prev_gap
        if gap != 0.0 and (guess - tau) * gap > 0.0:
            return tau
        return guess

    def remember(self, inputs: tuple[float, float, float, float], command: float,
                 stale: float) -> None:
        """This step's inputs and candidates, for the next step."""
        self.pair_prev_y, self.pair_prev_r, self.pair_prev_dr, self.pair_prev_ddr = inputs
        self.pair_prev_command, self.pair_prev_stale = command, stale
        self.pair_has_prev = 1.0

    def get_state(self) -> dict[str, float]:
        return {key: getattr(self, key) for key in STATE_KEYS}

    def set_state(self, state: dict[str, float]) -> None:
        for key in STATE_KEYS:
            setattr(self, key, float(state[key]))
