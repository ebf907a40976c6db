"""Impact model between a ball and a racket: eqs. (2)–(4) of the report.

Along the racket normal n (unit), with α the coefficient of restitution,

    (ḃ'_n − v'_n) = −α (ḃ_n − v_n)                                                     (2)

and for a racket much heavier than the ball (v'_n = v_n)

    ḃ'_n = ḃ_n + (1 + α)(v_n − ḃ_n);                                                   (3)

the tangential velocity of the ball is unchanged. Two laws choose the racket normal for a
wanted outgoing velocity:

* ``exact``: by (3) the velocity change is along n, so n ∝ v_out − v_in.
* ``eq4``: the report's heuristic n' = (−n̂ + n_r)/2 between the directions n̂ before and n'
  after the impact. Read as the mirror rule it states (the normal bisects the reversed
  incoming and the outgoing directions), n_r ∝ n' − n̂. Solving (4) literally for n_r instead
  (n_r = 2n' + n̂) tilts the racket the wrong way for a vertical incoming ball (twice the
  outgoing angle instead of half of it), so the bisector reading is the one implemented. It
  equals ``exact`` when the ball's speed is the same before and after; otherwise the ball
  leaves in a slightly different direction than wanted.

In both cases the racket's normal speed at impact follows from (3).

The equations are compiled (numba) so that the observer's and the planner's kernels use them
from here; their numbers are numpy's (3-vector dots through the same BLAS call).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def rebound(v_ball: np.ndarray, v_racket: np.ndarray, n: np.ndarray, alpha: float) -> np.ndarray:
    """Ball velocity just after the impact, eq. (3). ``n`` is the unit racket normal.

    The tangential velocity is unchanged; along n the ball gains (1 + α)(v_n − ḃ_n).
    Compiled, so that the observer's kernels use this one form (np.dot is numpy's own `@`
    here: the numbers are the same)."""
    return v_ball + (1.0 + alpha) * np.dot(v_racket - v_ball, n) * n


def rebound_jacobian(n: np.ndarray, alpha: float) -> np.ndarray:
    """∂ḃ'/∂ḃ of eq. (3): I − (1 + α) n nᵀ (3×3; the racket's velocity is known exactly)."""
    return np.eye(3) - (1.0 + alpha) * np.outer(n, n)


@numba.njit(cache=True)
def racket_normal_speed(v_in: np.ndarray, v_out: np.ndarray, n: np.ndarray, alpha: float) -> float:
    """Normal speed v_n [m/s] the racket needs so that (3) gives ``v_out·n`` from ``v_in·n``."""
    return (np.dot(v_out, n) + alpha * np.dot(v_in, n)) / (1.0 + alpha)


@numba.njit(cache=True)
def norm(x: np.ndarray) -> float:
    """‖x‖ as ``np.linalg.norm`` computes it for a vector: √(x·x), the dot product BLAS's
    (numba's own norm calls BLAS's nrm2, which may differ in the last bit)."""
    return math.sqrt(np.dot(x, x))


@numba.njit(cache=True)
def normal_exact(v_in: np.ndarray, v_out: np.ndarray) -> np.ndarray:
    """Racket normal from (3): the velocity change is along the normal."""
    d = v_out - v_in
    return d / norm(d)


@numba.njit(cache=True)
def normal_eq4(v_in: np.ndarray, v_out: np.ndarray) -> np.ndarray:
    """Racket normal from the report's heuristic (4), read as the mirror bisector."""
    d = v_out / norm(v_out) - v_in / norm(v_in)
    return d / norm(d)
