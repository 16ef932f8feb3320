"""Interleaved timing, shared by the benchmarks: the machines are shared and noisy, so every
variant runs once per round, round after round, and the medians are compared."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def interleaved(variants: dict[str, Callable[[], object]], rounds: int,
                steps_per_call: int) -> tuple[dict[str, float], dict[str, list[float]]]:
    """(median, samples): microseconds per step of each variant, one call per round each."""
    samples: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, variant in variants.items():
            t0 = time.perf_counter()
            variant()
            samples[name].append((time.perf_counter() - t0) / steps_per_call * 1e6)
    return {name: statistics.median(values) for name, values in samples.items()}, samples
