"""The simulated camera: unlabelled, noisy, late detections of ball centres."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .params import VisionParams


@dataclass
class Frame:
    """One camera frame: where the camera saw balls, and when the picture was taken."""

    t_capture: float
    """capture time [s] (the camera's time stamp)"""
    t_delivery: float
    """when the frame reaches the observer [s]"""
    points: np.ndarray
    """(k, 3) detected ball centres [m], in no particular order"""


class Camera:
    """Captures the true ball centres at ``rate_hz``, adds Gaussian noise, misses each ball
    with probability ``dropout``, shuffles, and delivers the frame ``latency_s`` later."""

    def __init__(self, params: VisionParams, rng: np.random.Generator) -> None:
        self.rng = rng
        self.configure(params)
        self.reset()

    def configure(self, params: VisionParams) -> None:
        self.period = 1.0 / params.rate_hz
        self.noise = params.noise_m
        self.latency = params.latency_s
        self.dropout = params.dropout

    def reset(self) -> None:
        self._next_capture = 0.0
        self._queue: deque[Frame] = deque()

    def due(self, t: float) -> bool:
        """Whether a frame is to be captured at time ``t`` [s]."""
        return t + 1e-9 >= self._next_capture

    def capture(self, t: float, true_points: np.ndarray) -> None:
        """Take a frame at ``t`` of the balls at ``true_points`` (k, 3)."""
        self._next_capture += self.period
        if self._next_capture <= t:  # the rate was raised, or time jumped: resynchronise
            self._next_capture = t + self.period
        k = len(true_points)
        if k:
            seen = self.rng.random(k) >= self.dropout
            pts = true_points[seen] + self.rng.normal(0.0, self.noise, (int(seen.sum()), 3))
            pts = pts[self.rng.permutation(len(pts))]
        else:
            pts = np.zeros((0, 3))
        self._queue.append(Frame(t, t + self.latency, pts))

    def deliver(self, t: float) -> list[Frame]:
        """Frames whose delivery time has come by ``t`` [s], oldest first."""
        out = []
        while self._queue and self._queue[0].t_delivery <= t + 1e-9:
            out.append(self._queue.popleft())
        return out
