"""Input extrapolation of the master: a polynomial of order 0, 1 or 2 through past outputs.

A co-simulation FMU holds its inputs across a macro step (zero-order hold). When the signal
behind an input is smooth (a continuous-time controller's torque, a plant's angle), holding
the last exchanged value costs one order: the coupling is first order whatever the FMUs'
integrators do. Extrapolating from the last K + 1 exchanged values with a polynomial of
degree K and giving the FMU the polynomial's *mean* over the coming step restores order
K + 1 for K = 1 (the integral of the input over the step, which is what a held input enters
a linear ODE through, is then exact to O(h^3)); K = 2 improves the constant further but a
held input cannot give order 3 (docs/cosimulation.md#input-extrapolation). On a uniform grid
the weights are those of Adams-Bashforth: (1), (3/2, -1/2), (23/12, -16/12, 5/12).

The extrapolated values serve the step only: an FMU's outputs are read at the values it is
exchanged, never at a mean over the coming step (an output with direct feedthrough read at
the mean would belong half a step later, an O(h) error that caps every K at order 1). Under
Gauss-Seidel the exchange sets the exchanged values, reads, and sets the means last
(``serve``); under Jacobi, whose reads come before the exchange, the inputs take the
polynomial's value at the end of the step just made (``predict``) before the reads, as an FMU
given input derivatives ends its step on its polynomial (docs/cosimulation.md#input-extrapolation).

``mean_weights`` is the pure maths; ``Extrapolator`` applies it to one instance's connected
inputs in the exchange (flexcosim.master.exchange). Order 0 is the hold: the exchange is then
compiled without any extrapolator, so default runs stay bit-identical.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence

#: the extrapolation orders the master offers (0 = hold the last value, the default)
EXTRAPOLATION_ORDERS = (0, 1, 2)


def check_order(order: int) -> int:
    """``order`` if it is one of EXTRAPOLATION_ORDERS, else ValueError naming the option."""
    if isinstance(order, bool) or order not in EXTRAPOLATION_ORDERS:
        raise ValueError(f"--extrapolation {order!r}: choose one of "
                         f"{', '.join(map(str, EXTRAPOLATION_ORDERS))}")
    return int(order)


def mean_weights(times: Sequence[float], start: float, end: float) -> list[float]:
    """Weights w_i such that sum(w_i y_i) is the mean over [start, end] of the polynomial
    of degree len(times) - 1 through the points (times[i], y_i).

    The Lagrange basis polynomials are integrated exactly (Gauss-Legendre with two points is
    exact up to degree 3, enough for degree 2). ``start == end`` gives the value at start.
    """
    n = len(times)
    if end <= start:
        nodes, node_weights = [start], [1.0]
    else:
        mid, half = 0.5 * (start + end), 0.5 * (end - start)
        offset = half / 3.0 ** 0.5
        nodes, node_weights = [mid - offset, mid + offset], [0.5, 0.5]
    weights = []
    for i in range(n):
        total = 0.0
        for x, a in zip(nodes, node_weights):
            basis = 1.0
            for j in range(n):
                if j != i:
                    basis *= (x - times[j]) / (times[i] - times[j])
            total += a * basis
        weights.append(total)
    return weights


class Extrapolator:
    """Extrapolates one instance's connected inputs: ``wrap(set_call)`` gives a set call that
    records the exchanged (raw) values at the instance's time, writes the extrapolated ones,
    calls ``set_call`` and puts the raw values back (so later moves and recorded rows see the
    exchanged values). ``step`` is the macro step, ``stop`` the run's end (a shortened last
    step is averaged over its own length). Until K + 1 points exist the order is lower.
    """

    def __init__(self, instance, order: int, step: float, stop: float) -> None:
        self.instance = instance
        self.order = check_order(order)
        self.step = step
        self.stop = stop
        self.history: deque[tuple[float, list[float]]] = deque(maxlen=self.order + 1)

    def record(self, time: float, values: Sequence[float]) -> None:
        """Keep the raw values of the point at ``time`` (a second set at the same point
        replaces the first)."""
        if self.history and self.history[-1][0] == time:
            self.history.pop()
        self.history.append((time, list(values)))

    def _combined(self, start: float, end: float) -> list[float]:
        """The mean over [start, end] (the value at start if end == start) of the polynomial
        through the recorded points, newest point first in the fit."""
        points = list(reversed(self.history))
        weights = mean_weights([t for t, _ in points], start, end)
        result = []
        for i in range(len(points[0][1])):
            total = 0.0  # left to right, as the compiled core adds (sum() compensates from 3.12)
            for w, (_, values) in zip(weights, points):
                total += w * values[i]
            result.append(total)
        return result

    def extrapolated(self, time: float) -> list[float]:
        """The values to hold across [time, time + step] (newest point first in the fit)."""
        return self._combined(time, min(time + self.step, self.stop))

    def predicted(self, time: float) -> list[float]:
        """The polynomial's value at ``time`` (the end of the step it served)."""
        return self._combined(time, time)

    def _setting(self, values: Callable[[float], list[float]],
                 set_call: Callable[[], int]) -> Callable[[], int]:
        """A set call that writes ``values(time)`` into the inputs, calls ``set_call`` and puts
        the exchanged values back (so later moves and recorded rows see them)."""
        instance = self.instance

        def call() -> int:
            inputs = instance.input_values
            raw = list(inputs)
            for i, value in enumerate(values(instance.time)):
                inputs[i] = value
            try:
                return set_call()
            finally:
                for i, value in enumerate(raw):
                    inputs[i] = value

        return call

    def recording(self, set_call: Callable[[], int]) -> Callable[[], int]:
        """The set call of the exchanged values, which it records first (Gauss-Seidel's set:
        the outputs read after it belong to these values)."""
        instance = self.instance

        def call() -> int:
            self.record(instance.time, instance.input_values)
            return set_call()

        return call

    def serve(self, set_call: Callable[[], int]) -> Callable[[], int]:
        """The set call of the means over the coming step, from the points recorded (the
        exchange's last call: nothing is read at them before the step)."""
        return self._setting(self.extrapolated, set_call)

    def predict(self, set_call: Callable[[], int]) -> Callable[[], int]:
        """The set call of the polynomial's value at the end of the step just made (Jacobi,
        before its reads); nothing to set before the first point."""
        setting = self._setting(self.predicted, set_call)

        def call() -> int:
            return setting() if self.history else 0

        return call

    def wrap(self, set_call: Callable[[], int]) -> Callable[[], int]:
        """Record the exchanged values and set the means over the coming step (status returned
        as set_call's): what sets an instance's inputs again for a step of another length."""
        instance = self.instance
        serve = self.serve(set_call)

        def call() -> int:
            self.record(instance.time, instance.input_values)
            return serve()

        return call
