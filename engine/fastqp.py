"""The controller's hot path, compiled: one numba kernel per tick and arm that fills the QP of
§III-B in DAQP's stacked form straight from the arm's state, its reference and its last
command.

It computes exactly what the readable path computes — the tasks (`engine.tasks`), the limits
and the command bounds (`engine.limits`), the QP (`engine.qp.build_qp`) and DAQP's layout
(`engine.solver.daqp_form`) — in one pass over preallocated arrays, without a Python object
per row. Those modules stay the specification and serve the other solvers; tests check that
both paths give the same problem to within rounding (`tests/test_fastqp.py`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .kinematics import ArmState, Reference, manipulability_and_gradient
from .limits import CommandHistory
from .params import ControllerParams
from .solver import DAQP_EQUALITY, DAQP_INFINITY

N_EQ = 5
"""equality rows: blade position (3) and normal (2)"""


@numba.njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True)
def _normal_error(n, nd):
    """engine.rotations.normal_error, unrolled."""
    c = n[0] * nd[0] + n[1] * nd[1] + n[2] * nd[2]
    if c < -1.0 + 1e-9:
        # opposite: half a turn about a perpendicular axis (quat_between)
        p0, p1, p2 = _cross(n[0], n[1], n[2], 1.0, 0.0, 0.0)
        if math.sqrt(p0 * p0 + p1 * p1 + p2 * p2) < 1e-6:
            p0, p1, p2 = _cross(n[0], n[1], n[2], 0.0, 1.0, 0.0)
        s = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        return np.array((p0 / s, p1 / s, p2 / s))
    e0, e1, e2 = _cross(n[0], n[1], n[2], nd[0], nd[1], nd[2])
    d = np.sqrt(2.0 * (1.0 + c))
    return np.array((e0 / d, e1 / d, e2 / d))


@numba.njit(cache=True)
def _rate(k2, gap, brake, braking):
    """LimitRows.approach_rate for one row."""
    rate = k2 * gap
    if braking and gap > 0.0:
        r = math.sqrt(2.0 * brake * gap)
        if r < rate:
            rate = r
    return rate


@numba.njit(cache=True)
def assemble(
    J,
    q,
    q_min,
    q_max,
    dq_max,
    ddq_max,
    dddq_max,
    p,
    R,
    p_wrist,
    other,
    has_other,
    ref,
    u_prev,
    a_prev,
    dt,
    gains,
    joint_w,
    robot,
    blade_radius,
    H,
    f,
    C,
    upper,
    lower,
    sense,
    fallback,
):
    """Fill (H, f, C, upper, lower, sense) of one arm's QP, DAQP's form, and ``fallback``
    (joints that fell back to braking); returns (√det(JJᵀ), whether the objective and the
    constraints' right-hand sides are all finite, the number of joints that fell back).

    ``other``: the other arm's blade centre and wrist (6); ``ref``: p, v, n, ω (12);
    ``gains``: k₁, k₁(orientation), k₂, w₁, w₂, manipulability weight, joint margin,
    separation, wrist radius, lowest blade height, velocity scale, braking, Cartesian braking,
    correction acceleration, correction angular acceleration (15)."""
    n = q.size
    n_ineq = 2 * n + (2 if has_other else 1)
    N = n + N_EQ + n_ineq
    (k1, k1o, k2, w1, w2, mw, margin, sep, wrist_r, z_min, vscale, braking, cbrake, ca, cw) = (
        gains[0],
        gains[1],
        gains[2],
        gains[3],
        gains[4],
        gains[5],
        gains[6],
        gains[7],
        gains[8],
        gains[9],
        gains[10],
        gains[11],
        gains[12],
        gains[13],
        gains[14],
    )
    # -- objective: ½xᵀHx + fᵀx, H twice the report's weights ---------------------------------
    H[:, :] = 0.0
    for i in range(n):
        H[i, i] = 2.0 * joint_w[i]
    for i in range(N_EQ):
        H[n + i, n + i] = 2.0 * w1
    for i in range(n_ineq):
        H[n + N_EQ + i, n + N_EQ + i] = 2.0 * w2
    m, grad = manipulability_and_gradient(J)
    f[:] = 0.0
    for i in range(n):
        f[i] = -mw * grad[i]
    # -- rows: C = [G (n_ineq); A (N_EQ)] -------------------------------------------------------
    C[:, :] = 0.0
    eq0 = n_ineq  # first equality row of C
    # position task: J_v θ̇ + ν₁ = v_ref + correction
    e0, e1, e2 = p[0] - ref[0], p[1] - ref[1], p[2] - ref[2]
    k = k1
    if robot:
        size = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if size > 0.0:
            kk = math.sqrt(2.0 * ca / size)
            if kk < k:
                k = kk
    target = np.empty(N_EQ)
    target[0] = ref[3] - k * e0
    target[1] = ref[4] - k * e1
    target[2] = ref[5] - k * e2
    for r in range(3):
        for j in range(n):
            C[eq0 + r, j] = J[r, j]
    # normal task: B J_ω θ̇ + ν₁ = B (ω_ref + 2 k ε), B the blade axes (R's first columns)
    nvec = np.array((R[0, 2], R[1, 2], R[2, 2]))
    eps = _normal_error(nvec, ref[6:9])
    for r in range(2):
        b0, b1, b2 = R[0, r], R[1, r], R[2, r]
        for j in range(n):
            C[eq0 + 3 + r, j] = b0 * J[3, j] + b1 * J[4, j] + b2 * J[5, j]
        if not robot:  # the report's form: B (ω_ref + 2 k₁ ε)
            target[3 + r] = (
                b0 * (ref[9] + 2.0 * k1o * eps[0])
                + b1 * (ref[10] + 2.0 * k1o * eps[1])
                + b2 * (ref[11] + 2.0 * k1o * eps[2])
            )
    if robot:  # the tasks' base form: B ω_ref − k η, η = −2 B ε, k the square-root law
        eta0 = -2.0 * (R[0, 0] * eps[0] + R[1, 0] * eps[1] + R[2, 0] * eps[2])
        eta1 = -2.0 * (R[0, 1] * eps[0] + R[1, 1] * eps[1] + R[2, 1] * eps[2])
        k = k1o
        size = math.sqrt(eta0 * eta0 + eta1 * eta1)
        if size > 0.0:
            kk = math.sqrt(2.0 * cw / size)
            if kk < k:
                k = kk
        ff0 = R[0, 0] * ref[9] + R[1, 0] * ref[10] + R[2, 0] * ref[11]
        ff1 = R[0, 1] * ref[9] + R[1, 1] * ref[10] + R[2, 1] * ref[11]
        target[3] = ff0 + (-k * eta0)
        target[4] = ff1 + (-k * eta1)
    for r in range(N_EQ):
        C[eq0 + r, n + r] = 1.0
    # inequality rows: −∂η₂/∂θᵀθ̇ − ν₂ ≤ rate
    h = np.empty(n_ineq)
    for i in range(n):  # joint limits: θ − θ_min ≥ margin, θ_max − θ ≥ margin
        C[i, i] = -1.0
        C[n + i, i] = 1.0
        h[i] = _rate(k2, (q[i] - q_min[i]) - margin, braking * ddq_max[i], robot)
        h[n + i] = _rate(k2, (q_max[i] - q[i]) - margin, braking * ddq_max[i], robot)
    row = 2 * n
    if has_other:  # separation of the closest pair of blade and wrist spheres
        best = math.inf
        bi = 0
        bj = 0
        bc = 1.0
        for i in range(2):
            for j in range(2):
                ri = blade_radius if i == 0 else wrist_r
                rj = blade_radius if j == 0 else wrist_r
                a = p if i == 0 else p_wrist
                d0 = a[0] - other[3 * j]
                d1 = a[1] - other[3 * j + 1]
                d2 = a[2] - other[3 * j + 2]
                centre = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                gap = centre - (ri + rj)
                if gap < best:
                    best, bi, bj, bc = gap, i, j, centre
        a = p if bi == 0 else p_wrist
        c = max(bc, 1e-9)
        u0 = (a[0] - other[3 * bj]) / c
        u1 = (a[1] - other[3 * bj + 1]) / c
        u2 = (a[2] - other[3 * bj + 2]) / c
        if bi == 0:
            for j in range(n):
                C[row, j] = -(u0 * J[0, j] + u1 * J[1, j] + u2 * J[2, j])
        else:  # the wrist point: v = v_blade − [r]× ω, r = wrist − blade centre
            r0, r1, r2 = p_wrist[0] - p[0], p_wrist[1] - p[1], p_wrist[2] - p[2]
            for j in range(n):
                w0, w1_, w2_ = J[3, j], J[4, j], J[5, j]
                c0, c1, c2 = _cross(r0, r1, r2, w0, w1_, w2_)
                v0, v1, v2 = J[0, j] - c0, J[1, j] - c1, J[2, j] - c2
                C[row, j] = -(u0 * v0 + u1 * v1 + u2 * v2)
        h[row] = _rate(k2, best - sep, cbrake, robot)
        row += 1
    for j in range(n):  # blade height: p_z ≥ z_min
        C[row, j] = -J[2, j]
    h[row] = _rate(k2, p[2] - z_min, cbrake, robot)
    for i in range(n_ineq):
        C[i, n + N_EQ + i] = -1.0
    # -- bounds: the arm's limits relative to its last command ---------------------------------
    for i in range(n):
        v = vscale * dq_max[i]
        lo = -v
        hi = v
        fallback[i] = False
        if robot:
            ab = 2.0 * braking * ddq_max[i]
            up = q_max[i] - q[i]
            down = q[i] - q_min[i]
            b_hi = math.copysign(math.sqrt(ab * abs(up)), up) if up != 0.0 else 0.0
            b_lo = -(math.copysign(math.sqrt(ab * abs(down)), down) if down != 0.0 else 0.0)
            env_hi = min(hi, b_hi)
            env_lo = max(lo, b_lo)
            amax = ddq_max[i]
            rate = min(dddq_max[i] / amax, 1.0 / dt)
            a_hi = min(amax, rate * (env_hi - u_prev[i]))
            a_lo = max(-amax, rate * (env_lo - u_prev[i]))
            acc_hi = u_prev[i] + a_hi * dt
            acc_lo = u_prev[i] + a_lo * dt
            step = dddq_max[i] * dt
            jerk_hi = u_prev[i] + (a_prev[i] + step) * dt
            jerk_lo = u_prev[i] + (a_prev[i] - step) * dt
            lo = max(acc_lo, jerk_lo)
            hi = min(acc_hi, jerk_hi)
            if lo > hi:
                fallback[i] = True
                box_lo = max(jerk_lo, u_prev[i] - amax * dt)
                box_hi = min(jerk_hi, u_prev[i] + amax * dt)
                t = box_lo if acc_hi < jerk_lo else box_hi
                lo = t
                hi = t
        lower[i] = lo
        upper[i] = hi
    for i in range(N_EQ):
        lower[n + i] = -np.inf
        upper[n + i] = np.inf
    for i in range(n_ineq):
        lower[n + N_EQ + i] = 0.0
        upper[n + N_EQ + i] = np.inf
    for i in range(n_ineq):
        upper[N + i] = h[i]
        lower[N + i] = -DAQP_INFINITY
        sense[N + i] = 0
    for r in range(N_EQ):
        upper[N + n_ineq + r] = target[r]
        lower[N + n_ineq + r] = target[r]
        sense[N + n_ineq + r] = DAQP_EQUALITY
    for i in range(N):
        sense[i] = 0
    finite = True  # the state comes from the encoders: what can go wrong is the reference
    for i in range(N):
        finite = finite and math.isfinite(f[i])
    for i in range(N, upper.size):
        finite = finite and math.isfinite(upper[i])
    fallbacks = 0
    for i in range(n):
        fallbacks += fallback[i]
    return m, finite, fallbacks


@numba.njit(cache=True)
def finish(x, lower, upper, u_prev, dt, p, ref_p, dq, a):
    """The solved branch of ``ArmController._conclude``, compiled: ``dq`` ← the solution's θ̇
    clipped to this tick's bounds (as np.minimum(np.maximum(θ̇, lower), upper)), ``a`` ←
    (dq − u_prev)/dt; returns (‖ν₁‖, ‖ν₂‖, ‖p − p_ref‖)."""
    n = dq.size
    for i in range(n):
        v = x[i]
        lo = lower[i]
        hi = upper[i]
        v = v if v >= lo else lo
        v = v if v <= hi else hi
        dq[i] = v
        a[i] = (v - u_prev[i]) / dt
    nu1 = x[n : n + N_EQ]
    nu2 = x[n + N_EQ :]
    e = p - ref_p
    return math.sqrt(np.dot(nu1, nu1)), math.sqrt(np.dot(nu2, nu2)), math.sqrt(np.dot(e, e))


class FastQP:
    """Buffers and the call of :func:`assemble` for one arm (sizes fixed per other-arm case)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._buffers: dict[bool, tuple] = {}
        self.gains = np.empty(15)
        self.ref = np.empty(12)
        self.other = np.zeros(6)
        self.fallback = np.zeros(n, dtype=np.bool_)
        self.fallbacks = 0
        """joints that fell back to braking in the last build"""
        self.finite = True
        """whether the last build's objective and right-hand sides were all finite"""
        self._params: ControllerParams | None = None
        self._h_params: dict[bool, ControllerParams] = {}
        """per buffer set: the tree whose weights its H was last built from"""
        self.same_H = False
        """whether the last build's H is the one the build before it in the same buffers had
        (the same weights: the solver may keep its factorisation)"""
        self._joint_w = np.ones(n)

    def layout(self, has_other: bool) -> tuple[int, int, int]:
        """(n, equality rows, inequality rows)."""
        return self.n, N_EQ, 2 * self.n + (2 if has_other else 1)

    def _get(self, has_other: bool) -> tuple:
        b = self._buffers.get(has_other)
        if b is None:
            n, n_eq, n_ineq = self.layout(has_other)
            N = n + n_eq + n_ineq
            M = N + n_ineq + n_eq
            b = (
                np.zeros((N, N)),
                np.zeros(N),
                np.zeros((n_ineq + n_eq, N)),
                np.zeros(M),
                np.zeros(M),
                np.zeros(M, dtype=np.intc),
            )
            self._buffers[has_other] = b
        return b

    def _set_gains(self, params: ControllerParams) -> None:
        self.gains[:] = (
            params.k1,
            params.k1_orientation,
            params.k2,
            params.w1,
            params.w2,
            params.manipulability_weight,
            params.joint_margin_rad,
            params.separation_m,
            params.wrist_radius_m,
            params.racket_z_min_m,
            params.velocity_scale,
            params.braking,
            params.cartesian_braking,
            params.correction_acceleration,
            params.correction_angular_acceleration,
        )
        self._joint_w = np.asarray(params.joint_weights, dtype=float)
        self._params = params

    def build(
        self,
        state: ArmState,
        ref: Reference,
        other: ArmState | None,
        params: ControllerParams,
        last: CommandHistory,
        blade_radius: float,
    ) -> tuple[tuple, float]:
        """((H, f, C, upper, lower, sense), √det(JJᵀ)); ``self.fallback`` marks the joints
        that fell back to braking, ``self.fallbacks`` counts them, ``self.finite`` says
        whether the problem's numbers are all finite."""
        if params is not self._params:  # a new tree (they are immutable): its gains once
            self._set_gains(params)
        r = self.ref
        r[0:3], r[3:6], r[6:9], r[9:12] = ref.p, ref.v, ref.n, ref.omega
        has_other = other is not None
        if has_other:
            self.other[0:3] = other.p_racket
            self.other[3:6] = other.p_wrist
        bufs = self._get(has_other)
        self.same_H = self._h_params.get(has_other) is params
        self._h_params[has_other] = params
        m, self.finite, self.fallbacks = assemble(
            state.J,
            state.q,
            state.q_min,
            state.q_max,
            state.dq_max,
            state.ddq_max,
            state.dddq_max,
            state.p_racket,
            state.R_racket,
            state.p_wrist,
            self.other,
            has_other,
            r,
            last.u,
            last.a,
            last.dt,
            self.gains,
            self._joint_w,
            params.limits == "robot",
            blade_radius,
            *bufs,
            self.fallback,
        )
        return bufs, float(m)
