"""The 3D view: the DART world's own shapes, balls, parabolas, plans and impact-point gizmos.

The robot is one batched mesh per shape kind (box, cylinder, sphere; instances scaled to
each shape) and one per distinct mesh part (a URDF's mesh file, one part per colour,
instanced on every body that shows it: two copies of an arm share their meshes), so a frame
moves every link with a few messages, and a group whose bodies did not move (a robot's base,
its held head) sends none; the parabolas, planned throws,
racket normals and trails are one line-segment node each, whose arrays are replaced in
place. Nothing is created or removed per frame. Toon shading, no shadow maps and pixel-wide
lines keep a frame cheap for a browser that renders in software.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
import viser

from engine import flight
from engine.params import ImpactPoint, Params, changed_keys
from engine.rotations import quat_from_matrices, quat_z_axis, quat_z_to
from engine.snapshot import Snapshot, VisualShape

from .edits import Edits

ARM_COLORS = ((0.85, 0.25, 0.2), (0.2, 0.45, 0.9))
"""left, right: intercept markers, gizmo arrows, labels"""
BALL_COLORS = (
    (0.96, 0.62, 0.0),
    (0.17, 0.54, 0.24),
    (0.68, 0.24, 0.79),
    (0.08, 0.67, 0.75),
    (0.90, 0.29, 0.50),
)
"""ball k's colour: five hues apart from each other and from the arms' red and blue (one
warm colour only: amber, green, purple, cyan, pink)"""
RING_RADIUS_M = 0.03
"""radius of the ring that marks a planned intercept (a ring, not a ball)"""
_RING_SEGMENTS = 24
_LABEL_OFFSET = np.array([0.0, 0.0, -0.07])
"""a racket's label sits this far from its blade centre [m]"""
_UNMATCHED = (0.6, 0.6, 0.6)
_PATH_POINTS = 28
_TRAIL_FRAMES = 14
SHADOWS = False
"""shadow maps: pretty, but costly in a software-rendering browser"""
MATERIAL = "toon5"
"""cheap to shade; 'standard' (PBR) halves the frame rate of a software-rendering browser"""


def _linear(color: Sequence[float]) -> tuple[float, ...]:
    """sRGB → linear: the client converts a material's colour, not per-instance colours."""
    return tuple(float(c) ** 2.2 for c in color[:3])


def _rgb255(color: Sequence[float]) -> tuple[int, int, int]:
    return tuple(round(255 * float(c)) for c in color[:3])  # type: ignore[return-value]


# ----------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------


def polyline_segments(points: np.ndarray, *, dashed: bool = False) -> np.ndarray:
    """(n, 3) points → (n−1, 2, 3) segments (every other one when ``dashed``)."""
    seg = np.stack([points[:-1], points[1:]], axis=1)
    return seg[::2] if dashed else seg


def _unit_mesh(kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Unit box (side 1), cylinder (radius 1, height 1 along z) or sphere (radius 1)."""
    if kind == "box":
        mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=28)
    else:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    return np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32)


def _shape_scale(shape: VisualShape) -> tuple[float, float, float]:
    if shape.kind == "box":
        return tuple(float(s) for s in shape.size[:3])  # type: ignore[return-value]
    if shape.kind == "cylinder":
        r, h = shape.size[:2]
        return (float(r), float(r), float(h))
    r = float(shape.size[0])
    return (r, r, r)


def floor_height(shapes: Sequence[VisualShape], transforms: Sequence[np.ndarray]) -> float:
    """Height of the lowest corner of the shapes' bounding boxes (the robot's feet)."""
    corners = np.array(
        [[x, y, z, 1.0] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    )
    z = 0.0
    for s in shapes:
        T = np.asarray(transforms[s.body]) @ s.offset
        if s.kind == "mesh":
            assert s.vertices is not None
            lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
            box = np.c_[lo + (corners[:, :3] + 0.5) * (hi - lo), np.ones(len(corners))]
            z = min(z, float((T @ box.T)[2].min()))
            continue
        extent = np.array(_shape_scale(s)) * (1.0 if s.kind == "box" else 2.0)
        if s.kind == "cylinder":
            extent[2] /= 2.0  # height, not a radius
        world = (T @ (corners * np.r_[extent, 1.0]).T).T
        z = min(z, float(world[:, 2].min()))
    return z


# ----------------------------------------------------------------------------------------------
# Impact-point gizmos
# ----------------------------------------------------------------------------------------------


SIDES = ("left", "right")


@dataclass
class ImpactGizmos:
    """Each nominal impact point b_j^i as a dot with an arrow along n_j^i, and a draggable
    gizmo on it (which can be hidden; the dots and arrows stay).

    Dragging records an edit of the whole point (``planner.left.0``); the number inputs of
    the same keys follow through the runner's listeners. Moving the numbers moves the gizmo.
    """

    server: viser.ViserServer
    edits: Edits
    handles: dict[str, Any] = field(default_factory=dict)
    """'planner.left.0' → transform controls"""
    markers: dict[str, Any] = field(default_factory=dict)
    """'planner.left.0' → frame holding the dot, the arrow and the lane label"""
    lane_labels: dict[str, Any] = field(default_factory=dict)
    _set_wxyz: dict[str, np.ndarray] = field(default_factory=dict)
    _shown: Params | None = None
    visible: bool = True
    labels: bool = True
    """lane numbers (L1, R1, ...) under the nominal points"""

    def build(self, params: Params) -> None:
        for h in [*self.handles.values(), *self.markers.values()]:
            h.remove()
        self.handles, self.markers, self._set_wxyz, self.lane_labels = {}, {}, {}, {}
        scene = self.server.scene
        for a, side in enumerate(SIDES):
            for j, point in enumerate(getattr(params.planner, side)):
                key = f"planner.{side}.{j}"
                wxyz = quat_z_to(point.normal)
                marker = scene.add_frame(
                    f"/impact_points/{side}_{j}",
                    show_axes=False,
                    position=point.position,
                    wxyz=wxyz,
                )
                scene.add_line_segments(
                    f"/impact_points/{side}_{j}/normal",
                    np.array([[[0, 0, 0], [0, 0, 0.12]]], np.float32),
                    colors=ARM_COLORS[a],
                    thickness=3.0,
                    thickness_units="screen",
                )
                scene.add_icosphere(
                    f"/impact_points/{side}_{j}/dot",
                    radius=0.008,
                    color=_rgb255(ARM_COLORS[a]),
                    subdivisions=1,
                    material=MATERIAL,
                )
                self.lane_labels[key] = scene.add_label(
                    f"/impact_points/{side}_{j}/lane",
                    lane_label(a, j),
                    position=(0.0, 0.0, 0.15),
                    font_screen_scale=0.75,
                    anchor="bottom-center",
                    visible=self.labels,
                )
                h = scene.add_transform_controls(
                    f"/impact_gizmos/{side}_{j}",
                    scale=0.09,
                    line_width=1.5,
                    position=point.position,
                    wxyz=wxyz,
                    visible=self.visible,
                )
                self._set_wxyz[key] = wxyz
                h.on_update(self._callback(key, h))
                self.handles[key] = h
                self.markers[key] = marker
        self._shown = params

    def _callback(self, key: str, handle: Any):
        async def on_update(event: Any) -> None:
            if event.client is None:
                return
            current: ImpactPoint = _point(self.edits.runner.params, key)
            position = tuple(round(float(x), 4) for x in handle.position)
            wxyz = np.asarray(handle.wxyz, dtype=float)
            normal = current.normal
            if np.abs(np.abs(wxyz @ self._set_wxyz[key]) - 1.0) > 1e-7:  # it was turned
                normal = tuple(round(float(x), 4) for x in quat_z_axis(wxyz))
            if position == current.position and normal == current.normal:
                return
            self.edits.set(
                key,
                ImpactPoint(position, normal),
                view="gizmo",
                client=event.client,
                on_refused=lambda: self._place(key, _point(self.edits.runner.params, key)),
            )

        return on_update

    def _place(self, key: str, point: ImpactPoint, *, gizmo: bool = True) -> None:
        wxyz = quat_z_to(point.normal)
        marker = self.markers.get(key)
        if marker is not None:
            marker.position = point.position
            marker.wxyz = wxyz
        h = self.handles.get(key)
        if h is not None and gizmo:
            self._set_wxyz[key] = wxyz
            h.position = point.position
            h.wxyz = wxyz

    def show(self, params: Params) -> None:
        """Follow an accepted tree (skipping the gizmo being dragged)."""
        if self._shown is None:
            return
        shape = [len(getattr(params.planner, s)) for s in SIDES]
        if shape != [len(getattr(self._shown.planner, s)) for s in SIDES]:
            self.build(params)
            return
        origin = self.edits.origin
        changed = {
            ".".join(k.split(".")[:3])
            for k in changed_keys(self._shown, params)
            if k.startswith(("planner.left.", "planner.right."))
        }
        for key in changed & self.handles.keys():
            # the gizmo being dragged is already there; its dot and arrow follow
            self._place(key, _point(params, key), gizmo=origin != (key, "gizmo"))
        self._shown = params

    def set_visible(self, visible: bool) -> None:
        self.visible = visible
        for h in self.handles.values():
            h.visible = visible

    def set_labels(self, visible: bool) -> None:
        self.labels = visible
        for handle in self.lane_labels.values():
            handle.visible = visible


def lane_label(arm: int, j: int) -> str:
    """The label of racket ``arm``'s nominal point ``j``: L1, L2, ... / R1, R2, ... — the
    lane number, as in the Tuning tab's "left b₁ (lane 1)"."""
    return f"{'LR'[arm]}{j + 1}"


def ring_segments(center: np.ndarray, normal: np.ndarray, radius: float) -> np.ndarray:
    """(k, 2, 3) segments of a circle of ``radius`` around ``center``, across ``normal``."""
    n = np.asarray(normal, dtype=float)
    n = n / max(float(np.linalg.norm(n)), 1e-12)
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    phi = np.linspace(0.0, 2.0 * np.pi, _RING_SEGMENTS + 1)
    pts = center + radius * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)
    return polyline_segments(pts)


def _point(params: Params, key: str) -> ImpactPoint:
    _, side, j = key.split(".")
    return getattr(params.planner, side)[int(j)]


# ----------------------------------------------------------------------------------------------
# The per-frame view
# ----------------------------------------------------------------------------------------------


class SceneView:
    """Draws snapshots. Build once from a snapshot's ``shapes``; call :meth:`draw`
    inside ``server.atomic()`` from the update loop."""

    def __init__(
        self,
        server: viser.ViserServer,
        shapes: Sequence[VisualShape],
        first: Snapshot,
    ) -> None:
        self.server = server
        scene = server.scene
        self.show_paths = True
        self.show_trails = True
        self.meshes: list[Any] = []
        """one mesh per robot shape, in the order of ``self._bodies``"""
        self.balls: list[Any] = []
        self.grid: Any = None
        empty = np.zeros((1, 2, 3), np.float32)
        # Widths in pixels: world-unit lines get a second, blended pass in the viser client.
        # Per-vertex colours from the start: the viser client compiles a line's material for
        # uniform or per-vertex colour when the node is created, and does not switch later.
        black = np.zeros((1, 2, 3), np.uint8)

        def lines(name: str, thickness: float) -> Any:
            return scene.add_line_segments(
                name, empty, colors=black, thickness=thickness, visible=False,
                thickness_units="screen",
            )  # fmt: skip

        self.show_labels = True
        self.predicted = lines("/paths/predicted", 3.0)
        self.planned = lines("/paths/planned", 3.0)
        self.normals = lines("/paths/normals", 2.0)
        self.rings = lines("/paths/intercepts", 2.5)
        """each racket's planned intercept: a ring across the planned normal"""
        self.trails = lines("/trails", 2.0)
        self.racket_labels = [
            scene.add_label(
                f"/labels/racket_{side}",
                f"{side} racket",
                position=(0.5, 0.3 * (1 - 2 * a), 0.3),
                font_screen_scale=0.9,
                anchor="top-center",
            )
            for a, side in enumerate(SIDES)
        ]
        self._last_t = -1.0
        self._visible: dict[int, bool] = {}
        self.rebuild(shapes, first)

    def rebuild(self, shapes: Sequence[VisualShape], first: Snapshot) -> None:
        """(Re)create the meshes of the world's shapes (at start-up and after a rebuild)."""
        scene = self.server.scene
        for old in [*self.meshes, *self.balls, self.grid]:
            if old is not None:
                old.remove()
        n_bodies = len(first.body_transforms)
        n_balls = len(first.ball_positions)
        self.ball_body0 = n_bodies - n_balls
        robot = [s for s in shapes if s.body < self.ball_body0]
        z_floor = floor_height(robot, first.body_transforms)
        self.grid = scene.add_grid(
            "/floor",
            width=3.0,
            height=3.0,
            cell_size=0.1,
            section_size=0.5,
            position=(0.3, 0.0, z_floor),
            plane="xy",
            cell_color=(185, 185, 185),
            section_color=(120, 120, 120),
            shadow_opacity=0.0,
        )
        # One batched mesh per shape kind: a frame moves the whole robot with a few messages.
        self.meshes = []
        self._groups: list[tuple[np.ndarray, np.ndarray]] = []
        for kind in ("box", "cylinder", "sphere"):
            group = [s for s in robot if s.kind == kind]
            if not group:
                continue
            v, f = _unit_mesh(kind)
            n = len(group)
            self.meshes.append(
                scene.add_batched_meshes_simple(
                    f"/robot/{kind}",
                    v,
                    f,
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                    batched_positions=np.zeros((n, 3)),
                    batched_scales=np.array([_shape_scale(s) for s in group]),
                    batched_colors=np.array([_rgb255(_linear(s.color)) for s in group], np.uint8),
                    lod="off",
                    material=MATERIAL,
                    cast_shadow=SHADOWS,
                    receive_shadow=SHADOWS,
                )
            )
            self._groups.append(
                (np.array([s.body for s in group]), np.array([s.offset for s in group]))
            )
        # One batched mesh per distinct mesh part, instanced on every body that shows it.
        parts: dict[str, list[VisualShape]] = {}
        for s in robot:
            if s.kind == "mesh":
                parts.setdefault(s.mesh_key, []).append(s)
        for k, group in enumerate(parts.values()):
            n = len(group)
            self.meshes.append(
                scene.add_batched_meshes_simple(
                    f"/robot/mesh_{k}",
                    group[0].vertices,
                    group[0].faces,
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                    batched_positions=np.zeros((n, 3)),
                    batched_scales=np.ones((n, 3)),
                    batched_colors=np.array([_rgb255(_linear(s.color)) for s in group], np.uint8),
                    lod="off",
                    material=MATERIAL,
                    cast_shadow=SHADOWS,
                    receive_shadow=SHADOWS,
                )
            )
            self._groups.append(
                (np.array([s.body for s in group]), np.array([s.offset for s in group]))
            )
        self._sent: list[np.ndarray | None] = [None] * len(self.meshes)

        balls = sorted(
            (s for s in shapes if s.body >= self.ball_body0 and s.kind == "sphere"),
            key=lambda s: s.body,
        )
        self.ball_colors = np.array(
            [BALL_COLORS[i % len(BALL_COLORS)] for i in range(len(balls))], dtype=float
        ).reshape(-1, 3)
        self.balls = [
            scene.add_icosphere(
                f"/balls/ball_{i}",
                radius=float(s.size[0]),
                color=_rgb255(self.ball_colors[i]),
                subdivisions=2,
                material=MATERIAL,
                cast_shadow=SHADOWS,
                receive_shadow=SHADOWS,
                visible=False,
            )
            for i, s in enumerate(balls)
        ]
        self._trail = np.zeros((_TRAIL_FRAMES, n_balls, 3))
        self._trail_ok = np.zeros((_TRAIL_FRAMES, n_balls), dtype=bool)
        self.draw(first)

    # -- helpers -------------------------------------------------------------------------------

    def _set_visible(self, handle: Any, visible: bool) -> None:
        if self._visible.get(id(handle)) != visible:
            handle.visible = visible
            self._visible[id(handle)] = visible

    def _lines(self, handle: Any, segments: list[np.ndarray], colors: list[np.ndarray]) -> None:
        if not segments:
            self._set_visible(handle, False)
            return
        handle.points = np.concatenate(segments).astype(np.float32)
        handle.colors = (np.concatenate(colors) * 255).astype(np.uint8)
        self._set_visible(handle, True)

    # -- per frame -----------------------------------------------------------------------------

    def draw(self, snap: Snapshot) -> None:
        T = np.asarray(snap.body_transforms, dtype=float)
        for g, (mesh, (bodies, offsets)) in enumerate(zip(self.meshes, self._groups, strict=True)):
            pose = T[bodies]
            sent = self._sent[g]
            if sent is not None and np.array_equal(sent, pose):
                continue  # nothing of it moved: no message
            self._sent[g] = pose
            W = pose @ offsets
            mesh.batched_positions = W[:, :3, 3].astype(np.float32)
            mesh.batched_wxyzs = quat_from_matrices(W[:, :3, :3]).astype(np.float32)
        for ball, active, p in zip(self.balls, snap.ball_active, snap.ball_positions, strict=False):
            if active:
                ball.position = p
            self._set_visible(ball, bool(active))
        colors = self._track_colors(snap)
        self._draw_paths(snap, colors)
        self._draw_trails(snap)
        for label, arm in zip(self.racket_labels, snap.arms, strict=False):
            self._set_visible(label, self.show_labels)
            if self.show_labels:  # under the blade, following it
                below = np.asarray(arm.reference, dtype=float) + _LABEL_OFFSET
                label.position = tuple(float(x) for x in below)

    def _track_colors(self, snap: Snapshot) -> dict[int, np.ndarray]:
        """Colour of each track: that of the true ball nearest its estimate."""
        active = np.flatnonzero(snap.ball_active)
        out: dict[int, np.ndarray] = {}
        for est in snap.paths:
            color = np.array(_UNMATCHED)
            if active.size:
                d = np.linalg.norm(snap.ball_positions[active] - est.p, axis=1)
                k = int(np.argmin(d))
                if d[k] < 0.15:
                    color = self.ball_colors[active[k]]
            out[est.track] = color
        return out

    def _draw_paths(self, snap: Snapshot, colors: dict[int, np.ndarray]) -> None:
        segs, cols = [], []
        if self.show_paths:
            for path in snap.paths:
                s = polyline_segments(flight.sample(path.p, path.v, path.duration, _PATH_POINTS))
                segs.append(s)
                cols.append(np.broadcast_to(colors.get(path.track, _UNMATCHED), s.shape))
        self._lines(self.predicted, segs, cols)

        segs, cols, nsegs, ncols, rsegs, rcols = [], [], [], [], [], []
        for a, arm in enumerate(snap.arms):
            plan = arm.plan
            if plan is None or not self.show_paths:
                continue
            ring = ring_segments(np.asarray(plan.ball_hit), np.asarray(plan.normal), RING_RADIUS_M)
            rsegs.append(ring)
            rcols.append(np.broadcast_to(ARM_COLORS[a], ring.shape))
            out = flight.sample(plan.ball_hit, plan.v_out, plan.flight_time, 2 * _PATH_POINTS)
            s = polyline_segments(out, dashed=True)
            segs.append(s)
            cols.append(np.broadcast_to(colors.get(plan.track, ARM_COLORS[a]), s.shape))
            tip = plan.ball_hit + 0.1 * np.asarray(plan.normal)
            nsegs.append(np.array([[plan.ball_hit, tip]]))
            ncols.append(np.broadcast_to(ARM_COLORS[a], (1, 2, 3)))
        self._lines(self.planned, segs, cols)
        self._lines(self.normals, nsegs, ncols)
        self._lines(self.rings, rsegs, rcols)

    def _draw_trails(self, snap: Snapshot) -> None:
        if snap.t < self._last_t:  # a reset: forget the old trails
            self._trail_ok[:] = False
        self._last_t = snap.t
        self._trail = np.roll(self._trail, 1, axis=0)
        self._trail_ok = np.roll(self._trail_ok, 1, axis=0)
        self._trail[0] = snap.ball_positions
        self._trail_ok[0] = snap.ball_active
        if not self.show_trails:
            self._set_visible(self.trails, False)
            return
        a, b = self._trail[:-1], self._trail[1:]
        ok = self._trail_ok[:-1] & self._trail_ok[1:]
        ok &= np.linalg.norm(a - b, axis=-1) < 0.3
        frames, balls = np.nonzero(ok)
        if frames.size == 0:
            self._set_visible(self.trails, False)
            return
        segs = np.stack([a[frames, balls], b[frames, balls]], axis=1)
        fade = (1.0 - frames / _TRAIL_FRAMES)[:, None, None]
        base = self.ball_colors[balls][:, None, :]
        cols = np.broadcast_to(base * fade + (1.0 - fade) * 0.85, segs.shape)
        self._lines(self.trails, [segs], [cols])


# ----------------------------------------------------------------------------------------------
# The camera
# ----------------------------------------------------------------------------------------------

VIEW_FROM = np.array([-1.0, -0.4, 0.75])
"""where the camera looks from, relative to what it frames: behind the robot and above it,
so that the left arm is on the left of the picture (as the robot sees it)"""
FRAME_MARGIN = 1.08
"""room around what is framed"""
GRAVITY = 9.81


def pattern_box(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """The box the juggling fills: both rackets' nominal points, the rackets' reach below
    and beside them, the highest apex a throw may have (flight time plus its adjustment, or
    the apex height) and the launch height [m]."""
    pp = params.planner
    pts = np.array([p.position for p in (*pp.left, *pp.right)], dtype=float).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if pp.throw == "apex":
        rise = pp.apex_height_m
    else:
        f = pp.flight_time_s + pp.flight_time_adjust_s
        rise = GRAVITY * f * f / 8.0
    rise = max(rise, params.balls.launch_height_m)
    r = params.world.ball_radius_m + params.robot.racket.blade_radius_m
    lo = np.array([min(lo[0] - r, 0.0), lo[1] - r - 0.1, lo[2] - 0.25])
    hi = np.array([hi[0] + r, hi[1] + r + 0.1, hi[2] + rise + params.world.ball_radius_m])
    return lo, hi


def frame_box(
    lo: np.ndarray, hi: np.ndarray, *, aspect: float, fov: float
) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and look-at point that show the whole box from :data:`VIEW_FROM`, for
    a canvas of ``aspect`` (width/height) and a vertical field of view ``fov`` [rad]."""
    center = (np.asarray(lo, float) + np.asarray(hi, float)) / 2.0
    back = VIEW_FROM / np.linalg.norm(VIEW_FROM)  # towards the camera
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    tan_v = np.tan(max(fov, 0.1) / 2.0)
    tan_h = tan_v * max(aspect, 0.1)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    rel = corners - center
    depth = rel @ back
    need = np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v) + depth
    distance = float(need.max()) * FRAME_MARGIN
    return center + distance * back, center
