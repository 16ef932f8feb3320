"""The sensor and timing model between plant and controller (pure, standard library only).

Shipped inside SensorModel.fmu. On the measurement side the hub angle theta becomes the
measured angle y_measured: an encoder's quantisation to whole counts, a bias, additive white
Gaussian noise from a seeded generator, and a delay of whole samples; on the actuator side the
commanded torque u becomes the torque the amplifier delivers, through a first-order lag. Every
effect is off by default, and then each output is its input exactly (no arithmetic is done on
it), so that a loop with the sensor at its defaults runs bit for bit as one without it.

The generator is splitmix64 with Box-Muller: integer arithmetic modulo 2^64 and the libm calls
log, cos and sqrt, so that the C twin (fmus/native/sensor.c) draws the same numbers, bit for
bit. ``PARAMETERS`` declares the parameters once. Formulas: docs/fmus.md, "SensorModel".
"""

from __future__ import annotations

import math

import flexcosim_parameters as declared
from flexcosim_parameters import CrossRule, Parameter, nonnegative

#: The longest measurement delay, in samples (the C twin's ring buffer has this many slots).
DELAY_MAX = 1000

#: The largest encoder resolution and seed (FMI Integer values are 32-bit).
INT32_MAX = 2147483647

#: 2 pi, the double both twins use (an encoder count is 2 pi / counts_per_revolution rad).
TWO_PI = 6.283185307179586

#: splitmix64's increment and multipliers (Steele, Lea and Flood, "Fast splittable
#: pseudorandom number generators", 2014), and arithmetic modulo 2^64.
GAMMA = 0x9E3779B97F4A7C15
MIX1 = 0xBF58476D1CE4E5B9
MIX2 = 0x94D049BB133111EB
MASK64 = 0xFFFFFFFFFFFFFFFF

#: 2^-53: a 53-bit integer times this is a double in [0, 1), exactly.
UNIT_53 = 1.0 / 9007199254740992.0


PARAMETERS: tuple[Parameter, ...] = (
    Parameter("counts_per_revolution", 0, "1",
              "Encoder resolution in counts per revolution of the hub (0 = no quantisation)",
              type="Integer", minimum=0, maximum=INT32_MAX),
    Parameter("bias", 0.0, "rad", "Constant offset added to the measured angle"),
    nonnegative("noise_std", 0.0, "rad",
                "Standard deviation of the white Gaussian noise added to each sample (0 = none)"),
    Parameter("seed", 1, "1", "Seed of the noise generator (splitmix64): the same seed, the same noise",
              type="Integer", minimum=0, maximum=INT32_MAX),
    Parameter("delay_samples", 0, "1",
              f"Delay of the measurement in whole samples (communication steps), 0..{DELAY_MAX}",
              type="Integer", minimum=0, maximum=DELAY_MAX),
    nonnegative("torque_time_constant", 0.0, "s",
                "Time constant of the actuator's first-order torque lag (0 = none: tau_commanded = u)"),
)

#: No condition spans several parameters.
RULES: tuple[CrossRule, ...] = ()

DEFAULT_PARAMETERS: dict[str, float] = declared.defaults(PARAMETERS)


def validate_parameters(values: dict[str, float]) -> list[str]:
    """One message per invalid parameter, naming it, its value and what is allowed."""
    return declared.validate(PARAMETERS, values, RULES, "SensorModel")


# -- the generator ---------------------------------------------------------------------------

def splitmix64(state: int) -> tuple[int, int]:
    """(next state, 64-bit output) of splitmix64 from ``state`` (an integer in [0, 2^64))."""
    state = (state + GAMMA) & MASK64
    z = state
    z = ((z ^ (z >> 30)) * MIX1) & MASK64
    z = ((z ^ (z >> 27)) * MIX2) & MASK64
    return state, z ^ (z >> 31)


def normal_draw(state: int) -> tuple[int, float]:
    """(next state, a standard normal number): Box-Muller's cosine branch from two draws.

    u1 in (0, 1] (so that log(u1) is finite), u2 in [0, 1); n = sqrt(-2 log u1) cos(2 pi u2).
    """
    state, z1 = splitmix64(state)
    state, z2 = splitmix64(state)
    u1 = float((z1 >> 11) + 1) * UNIT_53
    u2 = float(z2 >> 11) * UNIT_53
    return state, math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


def initial_generator(seed: int) -> int:
    """The generator's state for ``seed``."""
    return int(seed) & MASK64


# -- the measurement and the actuator -------------------------------------------------------

def quantised(angle: float, counts_per_revolution: int) -> float:
    """``angle`` rounded to the nearest whole encoder count (2 pi / counts rad each)."""
    resolution = TWO_PI / counts_per_revolution
    return float(math.floor(angle / resolution + 0.5)) * resolution


def measured(theta: float, noise: float, p: dict[str, float]) -> float:
    """The sample of the angle ``theta`` with the standard normal ``noise``: quantised, plus
    the bias, plus noise_std times ``noise``; each effect applied only when it is on, so that
    at the defaults the sample is ``theta`` itself."""
    value = theta
    if p["counts_per_revolution"] != 0:
        value = quantised(value, p["counts_per_revolution"])
    if p["bias"] != 0.0:
        value = value + p["bias"]
    if p["noise_std"] != 0.0:
        value = value + p["noise_std"] * noise
    return value


def lagged_torque(tau_out: float, u: float, step: float, time_constant: float) -> float:
    """The lag's torque after ``step`` with the command ``u`` held: the exact solution of
    T tau' = u - tau over the step, u + (tau - u) exp(-step / T)."""
    return u + (tau_out - u) * math.exp(-step / time_constant)


class DelayLine:
    """The last ``delay`` samples (a ring buffer): what the sensor reports ``delay`` samples
    late. Before ``delay`` samples are taken it reports the first one (the loop starts at rest
    on its first sample)."""

    __slots__ = ("delay", "filled", "next", "ring")

    def __init__(self, delay: int) -> None:
        self.delay = delay
        self.ring = [0.0] * delay
        self.next = 0      # the slot the next sample goes to
        self.filled = 0    # samples held, at most delay

    def output(self, current: float) -> float:
        """The sample reported now, ``current`` being the sample of this instant."""
        if self.delay == 0 or self.filled == 0:
            return current
        return self.ring[0] if self.filled < self.delay else self.ring[self.next]

    def push(self, sample: float) -> None:
        """Take the sample of the communication point a step starts from."""
        if self.delay == 0:
            return
        self.ring[self.next] = sample
        self.next = (self.next + 1) % self.delay
        self.filled = min(self.filled + 1, self.delay)
