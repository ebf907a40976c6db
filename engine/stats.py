"""Bounded-memory statistics for runs of any length.

A :class:`Reservoir` keeps every sample until it is full (so short and medium runs report
exact medians and percentiles), then a uniform random sample of all it was given (Vitter's
Algorithm R with its own seeded generator: deterministic, and it draws nothing from the
simulation's random numbers).
"""

from __future__ import annotations

import random

import numpy as np


class Reservoir:
    """At most ``capacity`` samples of a stream, and the stream's count."""

    def __init__(self, capacity: int = 100_000, *, seed: int = 0) -> None:
        self.capacity = capacity
        self._data = np.empty(capacity)
        self._rng = random.Random(seed)
        self.count = 0
        """samples given so far (kept or not)"""

    def add(self, x: float) -> None:
        k = self.count
        self.count = k + 1
        if k < self.capacity:
            self._data[k] = x
            return
        j = self._rng.randrange(k + 1)
        if j < self.capacity:
            self._data[j] = x

    def clear(self) -> None:
        self.count = 0

    def __len__(self) -> int:
        return min(self.count, self.capacity)

    def values(self) -> np.ndarray:
        """The kept samples (a view; in arrival order until the reservoir is full)."""
        return self._data[: len(self)]

    def median(self) -> float | None:
        return float(np.median(self.values())) if len(self) else None

    def percentile(self, q: float) -> float | None:
        return float(np.percentile(self.values(), q)) if len(self) else None
