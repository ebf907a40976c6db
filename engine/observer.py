"""Ball observer: one filterpy Kalman filter per ball on the discrete form of eq. (1).

Detections arrive late and unlabelled. Each track keeps its filter at the capture time of its
last detection; a frame is associated to the tracks by Mahalanobis gating around each track's
prediction at the frame's capture time (nearest pairs first); detections left over start new
tracks; tracks not seen for ``timeout_s`` are dropped.

A detection outside every gate but within ``recover_distance_m`` of a track that got no
detection in that frame restarts that track's velocity (covariance inflated, then updated):
the ball met something the model did not predict. Two tracks that come to describe the same
ball are merged.

Impacts: the controller knows its rackets' motion exactly (joint encoders), so the observer keeps
a short history of each racket's pose and velocity. With ``impact = "model"``, whenever a
track's predicted path crosses a racket blade the filter applies eq. (3) at that instant (with
the model's α) and inflates its covariance; with ``"reinit"`` it does nothing special, the
post-impact detections fall outside the gate and restart the track as above.

The per-frame geometry (the gating's distances, the search for blade crossings) is compiled,
and so is the filter's step: filterpy's ``KalmanFilter`` holds each track's state, but its
``predict`` and ``update`` are replaced by kernels doing the same operations (see
:func:`_kalman_update`), because they were measured to dominate the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from filterpy.kalman import KalmanFilter

from .flight import GRAVITY, discrete_model, propagate
from .impact import rebound, rebound_jacobian
from .kinematics import ArmState
from .params import ObserverParams
from .stats import Reservoir

_H = np.hstack((np.eye(3), np.zeros((3, 3))))
_I = np.eye(6)
_HISTORY = 512
"""racket samples kept (0.5 s at 1 kHz: longer than any frame's latency)"""


@dataclass(frozen=True)
class BallEstimate:
    """A track's estimate extrapolated to the present."""

    track: int
    t: float
    p: np.ndarray
    v: np.ndarray
    position_std: float
    """√(trace of the position covariance / 3) [m]"""
    confirmed: bool
    t_last_impact: float | None
    """time of the last modelled racket impact [s]"""


@numba.njit(cache=True)
def _kalman_predict(
    x: np.ndarray, P: np.ndarray, F: np.ndarray, B: np.ndarray, Q: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``KalmanFilter.predict(u, B, F, Q)``: x = F x + B u, P = F P Fᵀ + Q (its
    fading-memory factor is 1 here). See :func:`_kalman_update`."""
    return np.dot(F, x) + np.dot(B, u), np.dot(np.dot(F, P), F.T) + Q


@numba.njit(cache=True)
def _kalman_update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``KalmanFilter.update(z, R)`` on (x, P): the gain K = P Hᵀ S⁻¹ with
    S = H P Hᵀ + R, x + K (z − H x), and the covariance in Joseph form,
    (I − K H) P (I − K H)ᵀ + K R Kᵀ.

    The same products in the same order as filterpy's, each through the same BLAS routine
    (gemm, gemv), and S⁻¹ by LAPACK's gesv against the identity as numpy's ``inv`` computes
    it, so the results are filterpy's to the bit (tests/test_observer.py checks it); what is
    left out is filterpy's bookkeeping (reshaping and deep-copying z, saving priors and
    posteriors, the attributes of every intermediate). Compiled because the filter's steps
    were measured to dominate the frame: filterpy's update took 35 µs and its predict 12 µs
    (three balls: about half of ``on_frame``), these take 5 µs and 3 µs."""
    y = z - np.dot(H, x)
    PHT = np.dot(P, H.T)
    SI = np.linalg.solve(np.dot(H, PHT) + R, np.eye(z.size))
    K = np.dot(PHT, SI)
    x = x + np.dot(K, y)
    I_KH = _I - np.dot(K, H)
    return x, np.dot(np.dot(I_KH, P), I_KH.T) + np.dot(np.dot(K, R), K.T)


@numba.njit(cache=True)
def _count_until(times: np.ndarray, count: int, t: float) -> int:
    """Logical index just past the last sample at or before ``t`` of a ring buffer holding the
    last samples of ``count`` (binary search)."""
    n = times.size
    lo, hi = count - min(count, n), count
    while lo < hi:
        mid = (lo + hi) // 2
        if times[mid % n] <= t:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def _blade_crossing(
    p: np.ndarray,
    v: np.ndarray,
    t0: float,
    t1: float,
    times: np.ndarray,
    centres: np.ndarray,
    normals: np.ndarray,
    velocities: np.ndarray,
    count: int,
    blade_radius: float,
    contact_offset: float,
    speed_bound: float,
) -> int:
    """Ring-buffer slot of the first sample in (t0, t1] at which the free-flight path (p, v
    at t0, eq. (1)) has crossed one racket's blade plane (ball centre from more than
    ``contact_offset`` in front to at most that), within ``blade_radius`` of the blade centre
    and moving towards the blade; −1 if none. The racket's samples are one row of a
    `RacketHistory` (``count`` recorded so far). Compiled: it runs for every track at every
    frame and every estimate."""
    if count == 0:
        return -1
    n = times.size
    speed = math.sqrt(np.dot(v, v)) + 10.0 * (t1 - t0)  # the ball's fastest in the interval
    last = (count - 1) % n
    d = p - centres[last]
    # a racket moves slower than speed_bound; its newest sample may be up to (t_last − t0) old
    lag = max(times[last] - t0, 0.0)
    reach = blade_radius + contact_offset + speed * (t1 - t0) + speed_bound * lag + 0.02
    if np.dot(d, d) > reach * reach:
        return -1  # too far from this racket to meet it in the interval
    # the samples in [last sample ≤ t0, t1]
    first = max(_count_until(times, count, t0) - 1, count - min(count, n))
    end = _count_until(times, count, t1)
    above = False
    for j in range(first, end):
        k = j % n
        b, vb = propagate(p, v, times[k] - t0)
        rel = b - centres[k]
        nrm = normals[k]
        s = ((rel[0] * nrm[0] + rel[2] * nrm[2]) + rel[1] * nrm[1]) - contact_offset
        if j > first and above and s <= 0.0:
            lateral = rel - np.dot(rel, nrm) * nrm
            approaching = np.dot(vb - velocities[k], nrm) < 0.0
            if approaching and math.sqrt(np.dot(lateral, lateral)) <= blade_radius:
                return k
        above = s > 0.0
    return -1


@numba.njit(cache=True)
def _first_crossing(
    p, v, t0, t1, times, centres, normals, velocities, count, blade_radius, contact_offset, speed
):
    """(racket, ring-buffer slot) of the earliest :func:`_blade_crossing` over every racket of
    a `RacketHistory` (the first racket on a tie), or (−1, −1)."""
    best_a, best_k = -1, -1
    for a in range(centres.shape[0]):
        k = _blade_crossing(
            p,
            v,
            t0,
            t1,
            times,
            centres[a],
            normals[a],
            velocities[a],
            count,
            blade_radius,
            contact_offset,
            speed,
        )
        if k >= 0 and (best_a < 0 or times[k] < times[best_k]):
            best_a, best_k = a, k
    return best_a, best_k


@numba.njit(cache=True)
def _extrapolate(
    x, t0, t, model, alpha, times, centres, normals, velocities, count, radius, offset, speed
):
    """A track's state ``x`` at ``t0`` taken to ``t`` by eq. (1), through eq. (3) at the
    first blade crossing on the way when ``model``: (p, v, time of that crossing or NaN)."""
    p, v = x[:3], x[3:]
    t_hit = np.nan
    if model and t > t0:
        a, k = _first_crossing(
            p, v, t0, t, times, centres, normals, velocities, count, radius, offset, speed
        )
        if a >= 0:
            t_hit = times[k]
            p, v = propagate(p, v, t_hit - t0)
            v = rebound(v, velocities[a, k], normals[a, k], alpha)
            t0 = t_hit
    p, v = propagate(p, v, t - t0)
    return p, v, t_hit


@numba.njit(cache=True)
def _mahalanobis(points: np.ndarray, centres: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances (tracks, detections) of each detection from each track's
    predicted position ``centres`` (t, 3), with the innovation covariances ``S`` (t, 3, 3):
    dᵀ S⁻¹ d, S⁻¹ by LAPACK's gesv against the identity as numpy's ``inv`` has it, the terms
    (d_j S⁻¹_jk) d_k summed in row-major order as numpy's einsum did, so the gating is
    bit-identical."""
    out = np.empty((centres.shape[0], points.shape[0]))
    for t in range(centres.shape[0]):
        SI = np.linalg.solve(S[t], np.eye(3))
        for i in range(points.shape[0]):
            d = points[i] - centres[t]
            m2 = 0.0
            for j in range(3):
                for k in range(3):
                    m2 += d[j] * SI[j, k] * d[k]
            out[t, i] = m2
    return out


@numba.njit(cache=True)
def _associate(points, centres, S, gate2):
    """Nearest pairs first: the (track, detection) pairs within the gate (squared distances of
    :func:`_mahalanobis` ≤ ``gate2``) taken in order of distance, ties by track then detection,
    each track and detection at most once; (tracks, detections) in the order taken."""
    m2 = _mahalanobis(points, centres, S)
    nt, nd = m2.shape
    flat = m2.ravel()
    inside = np.flatnonzero(flat <= gate2)
    order = inside[np.argsort(flat[inside], kind="mergesort")]
    used_t = np.zeros(nt, dtype=np.bool_)
    used_d = np.zeros(nd, dtype=np.bool_)
    tracks = np.empty(min(nt, nd), dtype=np.int64)
    dets = np.empty(min(nt, nd), dtype=np.int64)
    k = 0
    for f in order:
        ti, di = f // nd, f % nd
        if used_t[ti] or used_d[di]:
            continue
        used_t[ti] = True
        used_d[di] = True
        tracks[k] = ti
        dets[k] = di
        k += 1
    return tracks[:k], dets[:k]


@numba.njit(cache=True)
def _duplicates(x: np.ndarray, distance: float, speed: float) -> np.ndarray:
    """Which of the states ``x`` (t, 6), in order of precedence, duplicate one before them
    that is not itself a duplicate: positions closer than ``distance`` and velocities closer
    than ``speed`` (norms as numpy's, √(d·d) through BLAS's dot; compiled, it runs at every
    frame)."""
    dup = np.zeros(x.shape[0], dtype=np.bool_)
    for i in range(x.shape[0]):
        for j in range(i):
            if dup[j]:
                continue
            d = x[i] - x[j]
            p, v = d[:3], d[3:]
            if math.sqrt(np.dot(p, p)) < distance and math.sqrt(np.dot(v, v)) < speed:
                dup[i] = True
                break
    return dup


class RacketHistory:
    """Ring buffer of the rackets' blade centres, normals and velocities (controller side):
    one time per sample, one row of samples per racket."""

    def __init__(self, n_arms: int) -> None:
        self.t = np.full(_HISTORY, -np.inf)
        self.p = np.zeros((n_arms, _HISTORY, 3))
        self.n = np.zeros((n_arms, _HISTORY, 3))
        self.v = np.zeros((n_arms, _HISTORY, 3))
        self.i = 0
        """samples recorded so far"""

    def record(self, t: float, states: list[ArmState]) -> None:
        k = self.i % _HISTORY
        self.t[k] = t
        for a, state in enumerate(states):
            self.p[a, k] = state.p_racket
            self.n[a, k] = state.R_racket[:, 2]
            self.v[a, k] = state.v_racket
        self.i += 1


class Track:
    def __init__(self, ident: int, t: float, z: np.ndarray, params: ObserverParams) -> None:
        self.id = ident
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.x = np.r_[z, 0.0, 0.0, 0.0]
        kf.P = np.diag([params.measurement_noise_m**2] * 3 + [params.init_velocity_std**2] * 3)
        kf.H = _H
        kf.R = np.eye(3) * params.measurement_noise_m**2
        self.kf = kf
        self.t = t
        self.t_seen = t
        self.updates = 1
        self.t_impact: float | None = None
        self.alpha_probe: tuple | None = None
        """(t, normal, ball and racket normal speeds before, updates then) of the last
        modelled impact, until the detections after it have measured its α"""


class Observer:
    """See the module docstring."""

    def __init__(
        self,
        params: ObserverParams,
        *,
        alpha: float,
        ball_radius: float,
        blade_radius: float,
        blade_half_thickness: float,
        n_arms: int = 2,
    ) -> None:
        self.ball_radius = ball_radius
        self.blade_radius = blade_radius
        self.contact_offset = ball_radius + blade_half_thickness
        self.n_arms = n_arms
        self._alpha_param: float | None = None
        self.configure(params, alpha)
        self.reset()

    def configure(self, params: ObserverParams, alpha: float) -> None:
        """New parameters; ``alpha`` is the model's α as set (planner.alpha)."""
        self.params = params
        if alpha != self._alpha_param or params.alpha_learning_rate == 0.0:
            self.alpha = alpha  # a new model α (or no learning): start from it
            """the model's α of eq. (3): the one owner of it (the planner is given it)"""
        self._alpha_param = alpha
        self._R = np.eye(3) * params.measurement_noise_m**2
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def reset(self) -> None:
        self.tracks: list[Track] = []
        self.rackets = RacketHistory(self.n_arms)
        self._next_id = 0
        self.frames = 0
        self.impacts_modelled = 0
        self.recoveries = 0
        self.alpha = self._alpha_param
        self.alpha_measured = Reservoir(seed=9)
        """the α measured at each modelled impact"""

    # -- model ---------------------------------------------------------------------------------

    def _model(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = round(dt, 7)
        m = self._cache.get(key)
        if m is None:
            F, B = discrete_model(dt)
            q = self.params.accel_noise**2
            Q = np.zeros((6, 6))
            Q[:3, :3] = np.eye(3) * q * dt**3 / 3
            Q[:3, 3:] = Q[3:, :3] = np.eye(3) * q * dt**2 / 2
            Q[3:, 3:] = np.eye(3) * q * dt
            m = (F, B, Q)
            if len(self._cache) < 256:
                self._cache[key] = m
        return m

    def _crossing_args(self) -> tuple:
        """The racket history and geometry a search for a blade crossing takes."""
        h = self.rackets
        p = self.params
        return h.t, h.p, h.n, h.v, h.i, self.blade_radius, self.contact_offset, p.racket_speed_bound

    def _find_impact(
        self, p: np.ndarray, v: np.ndarray, t0: float, t1: float
    ) -> tuple[float, int, np.ndarray, np.ndarray] | None:
        """First crossing of a racket blade by the free-flight path (p, v at t0) in (t0, t1]:
        (time, racket, its normal and velocity then)."""
        h = self.rackets
        a, k = _first_crossing(p, v, t0, t1, *self._crossing_args())
        if a < 0:
            return None
        return float(h.t[k]), int(a), h.n[a, k].copy(), h.v[a, k].copy()

    def _advance(self, track: Track, t1: float) -> None:
        """Predict ``track`` to ``t1``, through a modelled impact if its path meets a racket."""
        kf = track.kf
        if self.params.impact == "model":
            x = kf.x
            hit = self._find_impact(x[:3], x[3:], track.t, t1)
            if hit is not None:
                t_hit, _arm, n, v_racket = hit
                self._predict(kf, t_hit - track.t)
                # eq. (3) on the state, and its Jacobian on the covariance
                M = np.eye(6)
                M[3:, 3:] = rebound_jacobian(n, self.alpha)
                vel = kf.x[3:]
                kf.x = np.r_[kf.x[:3], rebound(vel, v_racket, n, self.alpha)]
                kf.P = M @ kf.P @ M.T + np.diag(
                    [self.params.impact_position_std_m**2] * 3
                    + [self.params.impact_velocity_std**2] * 3
                )
                track.t = t_hit
                track.t_impact = t_hit
                track.alpha_probe = (t_hit, n, float(vel @ n), float(v_racket @ n), track.updates)
                self.impacts_modelled += 1
        self._predict(kf, t1 - track.t)
        track.t = t1

    def _predict(self, kf: KalmanFilter, dt: float) -> None:
        if dt <= 0.0:
            return
        F, B, Q = self._model(dt)
        kf.x, kf.P = _kalman_predict(kf.x, kf.P, F, B, Q, GRAVITY)

    def _update(self, kf: KalmanFilter, z: np.ndarray) -> None:
        kf.x, kf.P = _kalman_update(kf.x, kf.P, z, kf.H, self._R)

    # -- inputs --------------------------------------------------------------------------------

    def record_rackets(self, t: float, states: list[ArmState]) -> None:
        self.rackets.record(t, states)

    def on_frame(self, t_capture: float, points: np.ndarray) -> None:
        """Process one delivered camera frame (capture time ``t_capture`` [s])."""
        self.frames += 1
        p = self.params
        for tr in self.tracks:
            if tr.t < t_capture:
                self._advance(tr, t_capture)
        # gating: Mahalanobis distance of every (track, detection) pair, all tracks at once
        # (frames out of order cannot happen; be safe: a track ahead of the frame is left out)
        live = [ti for ti, tr in enumerate(self.tracks) if tr.t <= t_capture + 1e-9]
        used_t, used_d = set(), set()
        pairs = ()
        if live and len(points):
            kfs = [self.tracks[ti].kf for ti in live]
            S = np.array([kf.P[:3, :3] for kf in kfs]) + self._R
            x = np.array([kf.x[:3] for kf in kfs])
            lis, dis = _associate(points, x, S, p.gate**2)
            pairs = zip(lis.tolist(), dis.tolist(), strict=True)
        for li, di in pairs:
            ti = live[li]
            used_t.add(ti)
            used_d.add(di)
            tr = self.tracks[ti]
            self._update(tr.kf, points[di])
            tr.t_seen = t_capture
            tr.updates += 1
        for di in range(len(points)):
            if di in used_d:
                continue
            # A detection outside every gate but close to a track that got nothing this frame
            # is that ball after something the model missed (an impact, a wrong α): restart
            # the track's velocity from this detection rather than start a second track.
            near = None
            for ti, tr in enumerate(self.tracks):
                if ti in used_t:
                    continue
                dist = float(np.linalg.norm(points[di] - tr.kf.x[:3]))
                if dist <= p.recover_distance_m and (near is None or dist < near[0]):
                    near = (dist, ti)
            if near is not None:
                tr = self.tracks[near[1]]
                tr.kf.P = tr.kf.P + np.diag([0.0] * 3 + [p.init_velocity_std**2] * 3)
                tr.kf.P[:3, :3] += np.eye(3) * near[0] ** 2
                self._update(tr.kf, points[di])
                tr.t_seen = t_capture
                tr.updates += 1
                used_t.add(near[1])
                self.recoveries += 1
                continue
            self.tracks.append(Track(self._next_id, t_capture, points[di], p))
            self._next_id += 1
        self.tracks = [tr for tr in self.tracks if t_capture - tr.t_seen <= p.timeout_s]
        self._merge_duplicates()
        self._measure_alpha(t_capture)

    def _measure_alpha(self, t: float) -> None:
        """The α of each modelled impact, once detections have settled the velocity after it.

        From eq. (2): α = −(ḃ'_n − v_n)/(ḃ_n − v_n), with ḃ'_n the filter's velocity
        ``alpha_settle_s`` later taken back to the impact by eq. (1). With
        ``alpha_learning_rate`` > 0 the model's α follows these measurements (an exponential
        average); the planner is given it with every update."""
        p = self.params
        for tr in self.tracks:
            probe = tr.alpha_probe
            if probe is None or t - probe[0] < p.alpha_settle_s:
                continue
            tr.alpha_probe = None
            t_hit, n, b_n, v_n, updates = probe
            if (
                tr.updates - updates < p.alpha_min_updates
                or tr.t_impact != t_hit
                or v_n - b_n < p.graze_speed
            ):
                continue  # too few detections since, another impact, or a graze
            after = float((tr.kf.x[3:] - GRAVITY * (tr.t - t_hit)) @ n)
            alpha = -(after - v_n) / (b_n - v_n)
            if not p.alpha_plausible_min < alpha < p.alpha_plausible_max:
                continue
            self.alpha_measured.add(alpha)
            if p.alpha_learning_rate > 0.0:
                self.alpha += p.alpha_learning_rate * (min(alpha, 1.0) - self.alpha)

    def _merge_duplicates(self) -> None:
        """Two tracks on one ball (same place, same velocity): keep the older."""
        if len(self.tracks) < 2:
            return
        ranked = sorted(self.tracks, key=lambda x: -x.updates)
        p = self.params
        dup = _duplicates(np.array([tr.kf.x for tr in ranked]), p.merge_distance_m, p.merge_speed)
        if dup.any():
            self.tracks = sorted(
                (tr for tr, d in zip(ranked, dup, strict=True) if not d), key=lambda x: x.id
            )

    # -- outputs -------------------------------------------------------------------------------

    def estimates(self, t: float, *, confirmed_only: bool = True) -> list[BallEstimate]:
        """Every track's state extrapolated to ``t`` [s] (through modelled impacts)."""
        out = []
        for tr in self.tracks:
            confirmed = tr.updates >= self.params.confirm_detections
            if confirmed_only and not confirmed:
                continue
            model = self.params.impact == "model"
            p, v, t_hit = _extrapolate(tr.kf.x, tr.t, t, model, self.alpha, *self._crossing_args())
            t_impact = tr.t_impact if math.isnan(t_hit) else float(t_hit)
            std = float(np.sqrt(np.trace(tr.kf.P[:3, :3]) / 3.0))
            out.append(BallEstimate(tr.id, t, p, v, std, confirmed, t_impact))
        return out
