"""The truth: a DART world of two velocity-driven arms with rackets and free balls.

Contacts between racket and ball, ball and ball, and ball and arm are all DART's. A ball's
restitution coefficient is α_world and every other body's is 1, so DART's product gives
α_world for racket–ball and arm–ball contacts. Quadratic air drag, when switched on, is
applied here and only here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import dartpy as dart
import numpy as np

from .bounds import MAX_MESH_BYTES, MAX_MESH_FILES, MAX_MESH_SHAPES
from .files import FileAccess
from .meshes import MeshLoadError, load_parts
from .params import ParamError, Params
from .robot import DartArm, RobotError, load_robot
from .snapshot import VisualShape, frozen_array

MAX_BALLS = 5
_PARK_Z = -50.0
MESH_GREY = (0.62, 0.63, 0.65)
"""a mesh part whose URDF and file give no colour"""
MIN_ALPHA = 0.5
"""visuals more transparent than this (collision helpers some URDFs show) are not drawn"""
BALL_COLORS = (
    (1.0, 0.55, 0.0),
    (0.1, 0.6, 1.0),
    (0.2, 0.8, 0.25),
    (0.9, 0.2, 0.8),
    (0.95, 0.85, 0.1),
)


@dataclass(frozen=True)
class Contact:
    """A ball touching something during the last step."""

    ball: int
    arm: int | None
    """index of the racket it touches, None for anything else"""
    position: np.ndarray
    """the contact point [m]"""
    ball_position: np.ndarray
    """the ball's centre [m]"""


_DETECTORS = {
    "fcl": dart.collision.FCLCollisionDetector,
    "bullet": dart.collision.BulletCollisionDetector,
    "dart": dart.collision.DARTCollisionDetector,
    "ode": dart.collision.OdeCollisionDetector,
}


class World:
    """DART world; see the module docstring."""

    def __init__(
        self, params: Params, access: FileAccess | None = None, *, check_home: bool = True
    ) -> None:
        wp = params.world
        self.dt = wp.dt_s
        self.world = dart.simulation.World()
        self.world.setTimeStep(wp.dt_s)
        self.world.setGravity([0.0, 0.0, -9.81])
        self.world.setCollisionDetector(_DETECTORS[wp.collision_detector]())
        self.access = access or FileAccess()
        arms, held, warnings = load_robot(
            self.world,
            params.robot,
            self.access,
            check_home=check_home,
            torque=wp.actuation == "torque",
        )
        self.arms: list[DartArm] = arms
        self._held = held
        self.warnings: list[str] = warnings
        """what loading the robot had to say (held joints, a 6-joint arm, meshes not drawn)"""
        self.skeletons = []
        for arm in self.arms:
            if all(arm.skeleton is not s for s in self.skeletons):
                self.skeletons.append(arm.skeleton)
        self._commands = [np.zeros(s.getNumDofs()) for s in self.skeletons]
        self._skel_of_arm = [
            next(i for i, s in enumerate(self.skeletons) if s is arm.skeleton) for arm in self.arms
        ]
        self.actuation = wp.actuation
        """'velocity': DART's velocity actuators follow the commands exactly; 'torque': the
        joints are driven by torques from a joint-level loop (see :meth:`_torques`)"""
        self._last_command = [np.zeros(len(arm.dofs)) for arm in self.arms]
        self._integrated: list[np.ndarray | None] = [None for _ in self.arms]
        """per arm, the commanded positions (the velocity commands integrated)"""
        self.demanded_torque = [np.zeros(len(arm.dofs)) for arm in self.arms]
        """per arm, the torque the loop asked for in the last step, before clipping [N·m]"""
        for skel in self.skeletons:
            for j in range(skel.getNumBodyNodes()):
                for sn in skel.getBodyNode(j).getShapeNodes():
                    if sn.hasCollisionAspect():
                        dyn = sn.getDynamicsAspect() or sn.createDynamicsAspect()
                        dyn.setRestitutionCoeff(1.0)
        self.radius = wp.ball_radius_m
        self.balls: list[dart.dynamics.Skeleton] = []
        self._ball_bodies = []
        self._ball_dyn = []
        for i in range(MAX_BALLS):
            skel = dart.dynamics.Skeleton(f"ball{i}")
            _, body = skel.createFreeJointAndBodyNodePair()
            body.setName(f"ball{i}")
            m, r = wp.ball_mass_kg, wp.ball_radius_m
            body.setMass(m)
            inertia = 2.0 / 3.0 * m * r * r  # thin spherical shell
            body.setMomentOfInertia(inertia, inertia, inertia)
            sn = body.createShapeNode(dart.dynamics.SphereShape(r))
            sn.setName(f"ball{i}")
            sn.createVisualAspect().setColor(BALL_COLORS[i])
            sn.createCollisionAspect()
            self._ball_dyn.append(sn.createDynamicsAspect())
            self.world.addSkeleton(skel)
            self.balls.append(skel)
            self._ball_bodies.append(body)
        self.active = np.zeros(MAX_BALLS, dtype=bool)
        self._frame_owner: dict[str, tuple[str, int]] = {}
        for i in range(MAX_BALLS):
            self._frame_owner[f"ball{i}"] = ("ball", i)
        for a, arm in enumerate(self.arms):
            self._frame_owner[arm.blade.getName()] = ("racket", a)
        self._drag_k = 0.0
        self.bodies = [
            skel.getBodyNode(j)
            for skel in self.skeletons + self.balls
            for j in range(skel.getNumBodyNodes())
        ]
        """every body, robot first, then one per ball (the order of body_transforms)"""
        self.shapes = self._visual_shapes()
        self.configure(params)
        self.reset()

    # -- configuration -------------------------------------------------------------------------

    def configure(self, params: Params) -> None:
        """Apply the live (non-reset) world parameters."""
        wp = params.world
        for dyn in self._ball_dyn:
            dyn.setRestitutionCoeff(wp.alpha)
            dyn.setFrictionCoeff(wp.friction)
        area = math.pi * wp.ball_radius_m**2
        self._drag_k = 0.5 * wp.air_density * wp.drag_coefficient * area
        self.drop_height = wp.drop_height_m
        self._velocity_gain = wp.velocity_gain
        self._position_gain = wp.position_gain
        self._box = (tuple(wp.workspace_min), tuple(wp.workspace_max))

    def reset(self) -> None:
        self.world.setTime(0.0)
        for h in self._held:
            h.apply()
        for arm in self.arms:
            arm.set_positions(arm.home)
        for c in self._commands:
            c[:] = 0.0
        for c in self._last_command:
            c[:] = 0.0
        self._integrated = [None for _ in self.arms]
        for i in range(MAX_BALLS):
            self.park_ball(i)

    # -- balls ---------------------------------------------------------------------------------

    def place_ball(self, i: int, p: np.ndarray, v: np.ndarray) -> None:
        """Put ball ``i`` in play at ``p`` [m] with velocity ``v`` [m/s] (a launcher's throw)."""
        skel = self.balls[i]
        skel.setPositions(np.r_[0.0, 0.0, 0.0, p])
        skel.setVelocities(np.r_[0.0, 0.0, 0.0, v])
        self._ball_bodies[i].setGravityMode(True)
        skel.setMobile(True)
        self.active[i] = True

    def park_ball(self, i: int) -> None:
        """Take ball ``i`` out of play (far below the world, without gravity)."""
        skel = self.balls[i]
        skel.setPositions(np.r_[0.0, 0.0, 0.0, 10.0 * i, 0.0, _PARK_Z])
        skel.setVelocities(np.zeros(6))
        self._ball_bodies[i].setGravityMode(False)
        skel.setMobile(False)  # out of the dynamics (the step is 0.5–1.5 µs shorter)
        self.active[i] = False

    def ball_position(self, i: int) -> np.ndarray:
        return self.balls[i].getPositions()[3:]

    def ball_velocity(self, i: int) -> np.ndarray:
        return self.balls[i].getVelocities()[3:]

    def out_of_play(self, i: int) -> bool:
        """Whether active ball ``i`` has fallen below the rackets or left the workspace."""
        x, y, z = self.balls[i].getPositions()[3:].tolist()
        (x0, y0, z0), (x1, y1, z1) = self._box
        return z < self.drop_height or not (x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1)

    # -- stepping ------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return self.world.getTime()

    def command(self, arm: int, dq: np.ndarray) -> None:
        """Joint velocity command [rad/s] for one arm: its velocity actuators track it, or,
        torque-driven, its joint torque loop does."""
        self._commands[self._skel_of_arm[arm]][self.arms[arm].dofs] = dq

    def _torques(self, k: int, skel: dart.dynamics.Skeleton) -> np.ndarray:
        """The joint torque loop of a torque-driven arm, as a robot's own controller has it:
        computed torque from DART's mass matrix M, Coriolis and gravity terms h for the
        commanded motion, τ = M (u̇ + K_v (u − θ̇) + K_p (θ_u − θ)) + h, clipped to each
        joint's effort limit. u̇ is the change of the command over the step and θ_u the
        commanded velocity integrated from the joints' positions at the last reset."""
        u = self._commands[k]
        qdd = np.zeros(skel.getNumDofs())
        q = skel.getPositions()
        dq = skel.getVelocities()
        arms = [(i, a) for i, a in enumerate(self.arms) if self._skel_of_arm[i] == k]
        for i, arm in arms:
            ui = u[arm.dofs]
            wanted = self._integrated[i]
            if wanted is None:
                wanted = q[arm.dofs].copy()
            qdd[arm.dofs] = (
                (ui - self._last_command[i]) / self.dt
                + self._velocity_gain * (ui - dq[arm.dofs])
                + self._position_gain * (wanted - q[arm.dofs])
            )
            self._integrated[i] = wanted + ui * self.dt
            self._last_command[i] = ui.copy()
        tau = skel.getMassMatrix() @ qdd + skel.getCoriolisAndGravityForces()
        out = np.zeros(skel.getNumDofs())
        for i, arm in arms:
            demand = tau[arm.dofs]
            self.demanded_torque[i] = demand
            out[arm.dofs] = np.clip(demand, -arm.effort_max, arm.effort_max)
        return out

    def step(self) -> list[Contact]:
        """Advance one time step; returns the balls' contacts during it."""
        for k, (skel, cmd) in enumerate(zip(self.skeletons, self._commands, strict=True)):
            skel.setCommands(self._torques(k, skel) if self.actuation == "torque" else cmd)
        if self._drag_k > 0.0:
            for i in np.flatnonzero(self.active):
                v = self.ball_velocity(i)
                self._ball_bodies[i].setExtForce(-self._drag_k * np.linalg.norm(v) * v)
        self.world.step()
        result = self.world.getLastCollisionResult()
        n = result.getNumContacts()
        if n == 0:
            return []
        contacts = []
        for k in range(n):
            c = result.getContact(k)
            a = self._frame_owner.get(c.collisionObject1.getShapeFrame().getName())
            b = self._frame_owner.get(c.collisionObject2.getShapeFrame().getName())
            for x, y in ((a, b), (b, a)):
                if x is not None and x[0] == "ball":
                    arm = y[1] if (y is not None and y[0] == "racket") else None
                    ball = x[1]
                    contacts.append(
                        Contact(ball, arm, np.array(c.point), self.ball_position(ball).copy())
                    )
        return contacts

    # -- what the dashboard draws --------------------------------------------------------------

    def body_transforms(self) -> np.ndarray:
        """(bodies, 4, 4) world transforms of :attr:`bodies` (a read-only copy)."""
        return frozen_array([b.getTransform().matrix() for b in self.bodies])

    def _visual_shapes(self) -> tuple[VisualShape, ...]:
        """The drawable shapes of the world: boxes, cylinders, spheres and meshes (one
        :class:`VisualShape` per colour of a mesh file; see ``engine.meshes``)."""
        shapes = []
        mesh_files: set[str] = set()
        mesh_shapes = 0
        for b, body in enumerate(self.bodies):
            for sn in body.getShapeNodes():
                if not sn.hasVisualAspect():
                    continue
                shape = sn.getShape()
                kind = shape.getType()
                visual = sn.getVisualAspect()
                rgba = visual.getRGBA()
                if visual.isHidden() or rgba[3] < MIN_ALPHA:
                    continue
                color = (float(rgba[0]), float(rgba[1]), float(rgba[2]))
                offset = frozen_array(sn.getRelativeTransform().matrix())
                if kind == "MeshShape":
                    mesh_shapes += 1
                    mesh_files.add(shape.getMeshPath())
                    if mesh_shapes > MAX_MESH_SHAPES or len(mesh_files) > MAX_MESH_FILES:
                        raise RobotError(
                            "robot.left.urdf",
                            f"the robot has more than {MAX_MESH_SHAPES} visual meshes or "
                            f"{MAX_MESH_FILES} mesh files; at most these are drawn",
                        )
                    shapes.extend(self._mesh_shapes(b, shape, offset, sn, color))
                    continue
                if kind == "BoxShape":
                    entry = ("box", tuple(float(x) for x in shape.getSize()))
                elif kind == "CylinderShape":
                    entry = ("cylinder", (float(shape.getRadius()), float(shape.getHeight())))
                elif kind == "SphereShape":
                    entry = ("sphere", (float(shape.getRadius()),))
                else:
                    continue
                shapes.append(VisualShape(b, entry[0], entry[1], offset, color))
        return tuple(shapes)

    def _mesh_shapes(self, b: int, shape, offset, sn, color) -> list[VisualShape]:
        """The parts of one MeshShape: the URDF's colour where it gives one (DART then
        uses SHAPE_COLOR), else each part's material colour from the file, else grey."""
        path = shape.getMeshPath()
        scale = tuple(float(x) for x in shape.getScale())
        try:
            real = self.access.check(Path(path), key="robot", what="mesh", max_bytes=MAX_MESH_BYTES)
            parts = load_parts(real, scale)
        except (ParamError, MeshLoadError, OSError) as e:
            self.warnings.append(f"mesh of {sn.getName()} not drawn: {e}")
            return []
        urdf_color = shape.getColorMode() == dart.dynamics.MeshShape.ColorMode.SHAPE_COLOR
        out = []
        for k, part in enumerate(parts):
            c = color if urdf_color else (part.color or MESH_GREY)
            out.append(
                VisualShape(
                    b,
                    "mesh",
                    scale,
                    offset,
                    c,
                    vertices=part.vertices,
                    faces=part.faces,
                    mesh_key=f"{real}|{scale}|{k}",
                )
            )
        return out


def validate(params: Params, access: FileAccess | None = None) -> World:
    """Build the world once to check a tree's reset-time parameters and that the tree fits
    the robot; returns it (its ``warnings`` say what the user should know). Raises
    ParamError naming the key."""
    try:
        world = World(params, access)
    except ParamError:
        raise
    except Exception as e:  # DART's own errors
        raise ParamError("robot", f"could not build the world: {e}") from e
    params.check_robot([len(arm.dofs) for arm in world.arms])
    return world


def check_params(params: Params, access: FileAccess | None = None) -> list[int]:
    """:func:`validate`, returning the arms' joint counts."""
    return [len(arm.dofs) for arm in validate(params, access).arms]
