"""Solving the QP: the problem is a plain ``qpsolvers.Problem``, the solver selectable.
Each solver's own data layout lives here and nowhere else.

``quadprog`` and ``proxqp`` go through ``qpsolvers.solve_problem`` with the previous solution
as ``initvals``. For the two solvers that run every tick the wrapper's per-call work costs
more than the solve itself, so they are called through their own APIs on the same problem:
``osqp`` keeps one workspace per arm and only updates its numbers (fixed sparsity pattern,
warm-started; qpsolvers re-runs OSQP's setup on every call), ``daqp`` gets the constraints
stacked the way it wants them (:func:`daqp_form`) and starts cold: with the previous solution
as its primal start a solve took longer (median 26–28 µs against 16–19 µs cold over 3 s of
the three-ball cascade, this machine), and the QP is strictly convex, so the solution is the
same to rounding. The compiled path keeps one ``daqp.Model`` workspace per problem size and
only updates its numbers, the Hessian's factorisation only when the weights change: 7.4 µs
against ``daqp.solve``'s 9.3 µs (medians over 4000 problems of one arm), and the solutions
bit for bit those of ``daqp.solve`` (tests/test_fastqp.py). The results are the same
(tests/test_qp.py checks every solver against DAQP); ``tools/bench.py`` measures the times.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import qpsolvers
import scipy.sparse as sp

SOLVERS = ("daqp", "osqp", "quadprog", "proxqp")


class SolverUnavailable(RuntimeError):
    pass


@dataclass
class QPResult:
    x: np.ndarray | None
    found: bool
    seconds: float
    message: str = ""


class QPSolver:
    """Solves successive QPs of one arm (same sizes between calls)."""

    def __init__(self, name: str) -> None:
        if name not in SOLVERS:
            raise SolverUnavailable(
                f"unknown QP solver {name!r}; choose one of {', '.join(SOLVERS)}"
            )
        if name not in qpsolvers.available_solvers:
            raise SolverUnavailable(
                f"QP solver {name!r} is not installed (pip install qpsolvers[{name}])"
            )
        self.name = name
        self._daqp: dict[tuple[int, int], object] = {}
        """per problem size (variables, bounds + rows): a DAQP workspace"""
        self._x: np.ndarray | None = None
        self._osqp = None
        self._osqp_key: tuple | None = None

    def solve(self, problem: qpsolvers.Problem) -> QPResult:
        t0 = time.perf_counter()
        try:
            if self.name == "osqp":
                x = self._solve_osqp(problem)
            elif self.name == "daqp":
                x = self._solve_daqp(problem)
            else:
                initvals = (
                    self._x if self._x is not None and self._x.size == problem.q.size else None
                )
                sol = qpsolvers.solve_problem(problem, solver=self.name, initvals=initvals)
                x = sol.x if sol.found else None
        except Exception as e:  # a solver's own error is a failed solve, not a crash
            return QPResult(None, False, time.perf_counter() - t0, f"{type(e).__name__}: {e}")
        dt = time.perf_counter() - t0
        if x is None or not np.all(np.isfinite(x)):
            self._x = None
            return QPResult(None, False, dt, f"{self.name} found no solution")
        self._x = x
        return QPResult(x, True, dt)

    def solve_daqp_form(
        self,
        H: np.ndarray,
        f: np.ndarray,
        C: np.ndarray,
        upper: np.ndarray,
        lower: np.ndarray,
        sense: np.ndarray,
        *,
        same_H: bool = False,
    ) -> QPResult:
        """Solve a problem already in DAQP's form (engine.fastqp fills it) in the workspace
        for its size; ``same_H``: H is the one the last problem of this size had."""
        import daqp

        t0 = time.perf_counter()
        key = (f.size, upper.size)
        model = self._daqp.get(key)
        try:
            if model is None:
                model = daqp.Model()
                model.setup(H, f, C, upper, lower, sense)
                self._daqp[key] = model
            elif same_H:
                model.update(f=f, A=C, bupper=upper, blower=lower, sense=sense)
            else:
                model.update(H=H, f=f, A=C, bupper=upper, blower=lower, sense=sense)
            x, _obj, exitflag, _info = model.solve()
        except Exception as e:  # a solver's own error is a failed solve, not a crash
            self._daqp.pop(key, None)
            return QPResult(None, False, time.perf_counter() - t0, f"{type(e).__name__}: {e}")
        dt = time.perf_counter() - t0
        if exitflag <= 0 or not np.isfinite(x).all():
            self._daqp.pop(key, None)  # the next problem starts from a fresh workspace
            return QPResult(None, False, dt, f"daqp found no solution (exit flag {exitflag})")
        return QPResult(x, True, dt)

    def _solve_daqp(self, pb: qpsolvers.Problem) -> np.ndarray | None:
        import daqp

        C, upper, lower, sense = daqp_form(pb)
        x, _obj, exitflag, _info = daqp.solve(pb.P, pb.q, C, upper, lower, sense)
        return x if exitflag > 0 else None

    def _solve_osqp(self, pb: qpsolvers.Problem) -> np.ndarray | None:
        import osqp

        N = pb.q.size
        # constraints as l ≤ C x ≤ u: equalities, inequalities, bounds
        C = np.vstack((pb.A, pb.G, np.eye(N)))
        lo = np.concatenate((pb.b, np.full(pb.h.size, -np.inf), pb.lb))
        hi = np.concatenate((pb.b, pb.h, pb.ub))
        # fixed sparsity: the θ̇ columns are dense, slack columns as they are
        key = (N, C.shape[0])
        if self._osqp is None or self._osqp_key != key:
            mask_C = C != 0.0
            mask_C[: pb.A.shape[0] + pb.G.shape[0], :] |= _dense_columns(pb)
            mask_C[pb.A.shape[0] + pb.G.shape[0] :, :] |= np.eye(N, dtype=bool)
            self._mask_P = np.triu(np.ones((N, N), dtype=bool)) & (
                (pb.P != 0.0) | np.eye(N, dtype=bool)
            )
            P_pat = sp.csc_matrix(np.where(self._mask_P, 1.0, 0.0))
            C_pat = sp.csc_matrix(np.where(mask_C, 1.0, 0.0))
            self._P_idx = _csc_order(P_pat)
            self._C_idx = _csc_order(C_pat)
            solver = osqp.OSQP()
            P_csc = sp.csc_matrix(
                (np.triu(pb.P)[self._P_idx], P_pat.indices, P_pat.indptr), shape=(N, N)
            )
            C_csc = sp.csc_matrix((C[self._C_idx], C_pat.indices, C_pat.indptr), shape=C.shape)
            solver.setup(
                P_csc,
                pb.q,
                C_csc,
                lo,
                hi,
                verbose=False,
                warm_starting=True,
                polishing=True,
                eps_abs=1e-6,
                eps_rel=1e-6,
                max_iter=4000,
            )
            self._osqp = solver
            self._osqp_key = key
        else:
            self._osqp.update(q=pb.q, l=lo, u=hi, Px=np.triu(pb.P)[self._P_idx], Ax=C[self._C_idx])
            if self._x is not None:
                self._osqp.warm_start(x=self._x)
        res = self._osqp.solve(raise_error=False)
        status = str(res.info.status).lower()
        if not status.startswith("solved"):
            return None
        return res.x


DAQP_INFINITY = 1e30
"""DAQP's stand-in for an absent bound"""
DAQP_EQUALITY = 5
"""DAQP's sense code of an equality row (0: an inequality)"""


def daqp_form(pb: qpsolvers.Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(C, upper, lower, sense) with ``lower ≤ (x, C x) ≤ upper``, C = [G; A], as DAQP takes
    a problem: simple bounds first, then the inequality rows (no lower bound), then the
    equality rows (upper = lower = b)."""
    m_ineq = pb.G.shape[0]
    C = np.vstack((pb.G, pb.A))
    upper = np.concatenate((pb.ub, pb.h, pb.b))
    lower = np.concatenate((pb.lb, np.full(m_ineq, -DAQP_INFINITY), pb.b))
    sense = np.zeros(upper.size, dtype=np.intc)
    sense[pb.q.size + m_ineq :] = DAQP_EQUALITY
    return C, upper, lower, sense


def _dense_columns(pb: qpsolvers.Problem) -> np.ndarray:
    """Mask marking every entry of the θ̇ columns (where the Jacobians live) as structural.

    The QP has one slack per constraint row, so the θ̇ columns are the first N − rows."""
    rows = pb.A.shape[0] + pb.G.shape[0]
    m = np.zeros((rows, pb.q.size), dtype=bool)
    m[:, : pb.q.size - rows] = True
    return m


def _csc_order(pattern: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) index arrays listing a pattern's entries in CSC storage order."""
    rows = pattern.indices
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    return rows, cols
