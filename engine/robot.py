"""Arms in DART: loaded from URDF, a racket welded to each tip, read as :class:`ArmState`.

Any URDF works: the preset names, per arm, the file, the first and last link of the arm's
chain, where the URDF's root sits in the world, where the racket sits on the tip and the home
configuration. Arms that name the same file and the same mount pose share one loaded skeleton
(one URDF holding both arms); otherwise each arm loads its own copy. ``package://`` mesh URIs
are resolved by ``engine.files`` and handed to DART's loader.

Every joint outside the two chains (fingers, a head, a torso lift) is **held**: set to its
value from ``robot.hold`` (default 0, clipped into the joint's limits) and given DART's
``LOCKED`` actuator, which keeps its position and zero velocity through every step whatever
the rest of the robot does (measured on dartpy 6.20: a Panda's fingers over 5 s of shaking
the arm stay at their value to the last digit; left as the URDF has them, force actuators
without a force, they slide 1.35 m off the hand). A ``VELOCITY`` actuator commanded 0 holds
them as well; ``LOCKED`` needs no command, so nothing else has to remember them. The root
joint is fixed to the world, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import dartpy as dart
import numpy as np

from .bounds import MAX_JOINTS
from .files import FileAccess, RobotFiles
from .kinematics import ArmState
from .params import ArmParams, ParamError, RacketParams, RobotParams
from .rotations import transform

_RACKET_COLOR = np.array([0.75, 0.12, 0.1])
_HANDLE_COLOR = np.array([0.55, 0.36, 0.2])
_ZERO = np.zeros(3)
MIN_ARM_JOINTS = 6
"""the blade's position and normal take 5 of an arm's joints; below 6 nothing is left"""


_JAC_ROWS = np.array([3, 4, 5, 0, 1, 2])


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a run of consecutive increasing integers."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class RobotError(ParamError):
    """The robot description cannot be loaded as the preset says."""


def _isometry(T: np.ndarray) -> dart.math.Isometry3:
    iso = dart.math.Isometry3()
    iso.set_rotation(T[:3, :3])
    iso.set_translation(T[:3, 3])
    return iso


def load_skeleton(files: RobotFiles, name: str, key: str) -> dart.dynamics.Skeleton:
    """Parse a URDF whose meshes and packages ``engine.files`` has already checked."""
    loader = dart.utils.DartLoader()
    for package, directory in files.packages.items():
        loader.addPackageDirectory(package, str(directory))
    opts = loader.getOptions()
    opts.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
    loader.setOptions(opts)
    skel = loader.parseSkeleton(str(files.urdf))
    if skel is None:
        raise RobotError(key, f"DART could not parse {str(files.urdf)!r} as URDF")
    skel.setName(name)
    return skel


@dataclass
class DartArm:
    """One arm inside a DART skeleton, with its racket."""

    name: str
    skeleton: dart.dynamics.Skeleton
    dofs: np.ndarray
    """indices of the arm's joints among the skeleton's dofs"""
    tip: dart.dynamics.BodyNode
    racket: dart.dynamics.BodyNode
    blade: dart.dynamics.ShapeNode
    home: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    """joint velocity limits [rad/s]"""
    ddq_max: np.ndarray
    """joint acceleration limits [rad/s²]"""
    dddq_max: np.ndarray
    """joint jerk limits [rad/s³]"""
    effort_max: np.ndarray
    """joint torque limits [N·m]"""
    jac_columns: np.ndarray
    """columns of the racket's Jacobian that belong to the arm's dofs"""

    def __post_init__(self) -> None:
        # DART's Jacobian rows are (ω, v); ours are (v, ω). A run of consecutive indices is
        # read as a slice (a third of a fancy index's cost; the values are the same).
        self._dof_index = _as_slice(self.dofs)
        columns = _as_slice(self.jac_columns)
        fancy = isinstance(columns, np.ndarray)
        self._jac_index = np.ix_(_JAC_ROWS, columns) if fancy else (_JAC_ROWS, columns)

    def read_state(self) -> ArmState:
        """The arm's joint state and the racket's kinematics, from the encoders (exact)."""
        skel = self.skeleton
        dq = skel.getVelocities()[self._dof_index]
        J = self.racket.getWorldJacobian(_ZERO)[self._jac_index]
        # getTransform() is the world transform too, at half getWorldTransform()'s binding cost
        T = self.racket.getTransform().matrix()
        twist = J @ dq
        return ArmState(
            q=skel.getPositions()[self._dof_index],
            dq=dq,
            q_min=self.q_min,
            q_max=self.q_max,
            dq_max=self.dq_max,
            ddq_max=self.ddq_max,
            dddq_max=self.dddq_max,
            p_racket=T[:3, 3].copy(),
            R_racket=T[:3, :3].copy(),
            J=J,
            p_wrist=self.tip.getTransform().matrix()[:3, 3],
            v_racket=twist[:3],
            w_racket=twist[3:],
        )

    def set_positions(self, q: np.ndarray) -> None:
        q_all = self.skeleton.getPositions()
        q_all[self.dofs] = q
        self.skeleton.setPositions(q_all)
        dq_all = self.skeleton.getVelocities()
        dq_all[self.dofs] = 0.0
        self.skeleton.setVelocities(dq_all)


def _descends(tip: dart.dynamics.BodyNode, base: dart.dynamics.BodyNode) -> bool:
    """Whether ``base`` is a proper ancestor of ``tip``."""
    body = tip.getParentBodyNode()
    while body is not None:
        if body.getName() == base.getName():
            return True
        body = body.getParentBodyNode()
    return False


@dataclass
class HeldDofs:
    """The dofs of a joint outside both chains, held at ``value`` by a LOCKED actuator."""

    skeleton: dart.dynamics.Skeleton
    dofs: np.ndarray
    value: np.ndarray

    def apply(self) -> None:
        q = self.skeleton.getPositions()
        q[self.dofs] = self.value
        self.skeleton.setPositions(q)
        dq = self.skeleton.getVelocities()
        dq[self.dofs] = 0.0
        self.skeleton.setVelocities(dq)


def _hold_others(
    skeletons: list[dart.dynamics.Skeleton], arms: list[DartArm], robot: RobotParams
) -> tuple[list[HeldDofs], list[str]]:
    """Hold every joint outside the chains (see the module docstring); returns the held
    joints and a warning listing them (none if there are none)."""
    wanted = {h.name: (i, h.value) for i, h in enumerate(robot.hold)}
    chain_joint = {}
    for arm in arms:
        for d in arm.dofs:
            chain_joint[(id(arm.skeleton), int(d))] = arm.name
    held: list[HeldDofs] = []
    described: dict[str, str] = {}
    seen: set[str] = set()
    for skel in skeletons:
        for joint in skel.getJoints():
            n = joint.getNumDofs()
            if n == 0:
                continue
            dofs = [joint.getIndexInSkeleton(k) for k in range(n)]
            owner = chain_joint.get((id(skel), dofs[0]))
            name = joint.getName()
            if owner is not None:
                if name in wanted:
                    i = wanted[name][0]
                    raise RobotError(
                        f"robot.hold.{i}.name", f"{name!r} is a joint of the {owner} arm's chain"
                    )
                continue
            seen.add(name)
            target = wanted.get(name, (None, 0.0))[1]
            lo = np.array([skel.getPositionLowerLimit(d) for d in dofs])
            hi = np.array([skel.getPositionUpperLimit(d) for d in dofs])
            value = np.clip(np.full(n, target), lo, hi)
            joint.setActuatorType(dart.dynamics.ActuatorType.LOCKED)
            h = HeldDofs(skel, np.array(dofs), value)
            h.apply()
            held.append(h)
            unit = "m" if joint.getType() == "PrismaticJoint" else "rad"
            described[name] = f"{name} = {float(value[0]):.4g} {unit}"
    for name, (i, _) in wanted.items():
        if name not in seen:
            raise RobotError(
                f"robot.hold.{i}.name",
                f"no joint {name!r} outside the arms' chains in the robot "
                f"({', '.join(sorted(described)) or 'it has none'})",
            )
    if not described:
        return held, []
    text = (
        f"{len(described)} joint(s) outside the arms' chains are held (robot.hold): "
        + ", ".join(described.values())
    )
    return held, [text]


def _chain_dofs(skel, base: dart.dynamics.BodyNode, tip: dart.dynamics.BodyNode) -> list[int]:
    base_dofs = {base.getDependentGenCoordIndex(i) for i in range(base.getNumDependentGenCoords())}
    return [
        tip.getDependentGenCoordIndex(i)
        for i in range(tip.getNumDependentGenCoords())
        if tip.getDependentGenCoordIndex(i) not in base_dofs
    ]


def _add_racket(
    skel, tip: dart.dynamics.BodyNode, arm: ArmParams, racket: RacketParams, name: str
) -> tuple[dart.dynamics.BodyNode, dart.dynamics.ShapeNode]:
    joint, body = skel.createWeldJointAndBodyNodePair(tip)
    joint.setName(f"{name}_racket_mount")
    body.setName(f"{name}_racket")
    joint.setTransformFromParentBodyNode(_isometry(transform(arm.racket_xyz, arm.racket_rpy)))
    r, h = racket.blade_radius_m, racket.blade_thickness_m
    body.setMass(racket.mass_kg)
    body.setMomentOfInertia(
        racket.mass_kg * (3 * r * r + h * h) / 12,
        racket.mass_kg * (3 * r * r + h * h) / 12,
        racket.mass_kg * r * r / 2,
    )
    blade = body.createShapeNode(dart.dynamics.CylinderShape(r, h))
    blade.setName(f"{name}_blade")
    blade.createVisualAspect().setColor(_RACKET_COLOR)
    blade.createCollisionAspect()
    dyn = blade.createDynamicsAspect()
    dyn.setRestitutionCoeff(1.0)
    dyn.setFrictionCoeff(1.0)
    if racket.handle_length_m > 0:
        handle = body.createShapeNode(
            dart.dynamics.CylinderShape(racket.handle_radius_m, racket.handle_length_m)
        )
        handle.setName(f"{name}_handle")
        T = transform((0.0, r + racket.handle_length_m / 2, 0.0), (np.pi / 2, 0.0, 0.0))
        handle.setRelativeTransform(_isometry(T))
        handle.createVisualAspect().setColor(_HANDLE_COLOR)
        handle.createCollisionAspect()
        handle.createDynamicsAspect().setRestitutionCoeff(1.0)
    return body, blade


def load_arms(
    world: dart.simulation.World, robot: RobotParams, access: FileAccess
) -> list[DartArm]:
    """Load the arms' URDFs into ``world`` (see :func:`load_robot`); the arms only."""
    return load_robot(world, robot, access)[0]


def load_robot(
    world: dart.simulation.World,
    robot: RobotParams,
    access: FileAccess,
    *,
    check_home: bool = True,
    torque: bool = False,
) -> tuple[list[DartArm], list[HeldDofs], list[str]]:
    """Load the arms' URDFs into ``world`` (sharing skeletons where file and mount agree),
    hold every other joint; returns the arms, the held joints and warnings for the user.
    With ``check_home`` False a home of the wrong length or outside the limits is taken as
    zeros or clipped (for the home helper, which is there to replace it). The arms' joints get
    VELOCITY actuators, or FORCE ones with ``torque`` (the world's torque loop drives them)."""
    skeletons: dict[tuple, dart.dynamics.Skeleton] = {}
    result: list[DartArm] = []
    warnings: list[str] = []
    racket = robot.racket
    for name, arm in (("left", robot.left), ("right", robot.right)):
        key = f"robot.{name}"
        files = access.robot_files(arm.urdf, key=f"{key}.urdf", package_dirs=robot.package_dirs)
        path = files.urdf
        ident = (str(path), tuple(arm.mount_xyz), tuple(arm.mount_rpy))
        skel = skeletons.get(ident)
        if skel is None:
            skel = load_skeleton(files, f"robot{len(skeletons)}", f"{key}.urdf")
            mount = _isometry(transform(arm.mount_xyz, arm.mount_rpy))
            skel.getRootJoint().setTransformFromParentBodyNode(mount)
            world.addSkeleton(skel)
            skeletons[ident] = skel
        links = [skel.getBodyNode(i).getName() for i in range(skel.getNumBodyNodes())]
        base = skel.getBodyNode(arm.base_link)
        if base is None:
            raise RobotError(
                f"{key}.base_link", f"no link {arm.base_link!r} in {path.name} ({', '.join(links)})"
            )
        tip = skel.getBodyNode(arm.tip_link)
        if tip is None:
            raise RobotError(
                f"{key}.tip_link", f"no link {arm.tip_link!r} in {path.name} ({', '.join(links)})"
            )
        if not _descends(tip, base):
            raise RobotError(
                f"{key}.tip_link", f"{arm.tip_link!r} does not descend from {arm.base_link!r}"
            )
        dofs = _chain_dofs(skel, base, tip)
        joint_of = {
            j.getIndexInSkeleton(k): j for j in skel.getJoints() for k in range(j.getNumDofs())
        }
        for d in dofs:
            joint = joint_of[d]
            if joint.getType() != "RevoluteJoint":
                raise RobotError(
                    f"{key}.tip_link",
                    f"joint {joint.getName()!r} is a {joint.getType()}; only revolute joints "
                    "are supported in the arm's chain",
                )
        chain = f"the chain from {arm.base_link!r} to {arm.tip_link!r}"
        if len(dofs) < MIN_ARM_JOINTS:
            raise RobotError(
                f"{key}.tip_link",
                f"{chain} has {len(dofs)} joints; an arm needs at least {MIN_ARM_JOINTS} "
                "(the blade's position and normal take 5)",
            )
        if len(dofs) > MAX_JOINTS:
            raise RobotError(
                f"{key}.tip_link", f"{chain} has {len(dofs)} joints; at most {MAX_JOINTS}"
            )
        if len(dofs) == MIN_ARM_JOINTS:
            warnings.append(
                f"{key}: {chain} has {len(dofs)} joints: only the spin about the blade normal "
                "is left for the manipulability term (the blade's position and normal take 5; "
                "a 7-joint arm has two spare)"
            )
        for other in result:
            if other.skeleton is skel:
                shared = sorted(set(dofs) & {int(d) for d in other.dofs})
                if shared:
                    names = ", ".join(joint_of[d].getName() for d in shared)
                    raise RobotError(
                        f"{key}.base_link",
                        f"{chain} shares joints with the {other.name} arm's: {names}",
                    )
        if len(arm.home) != len(dofs) and check_home:
            raise RobotError(
                f"{key}.home", f"has {len(arm.home)} values but the chain has {len(dofs)} joints"
            )
        racket_bn, blade = _add_racket(skel, tip, arm, racket, name)
        dep = [
            racket_bn.getDependentGenCoordIndex(i)
            for i in range(racket_bn.getNumDependentGenCoords())
        ]
        columns = np.array([dep.index(d) for d in dofs])
        actuator = (
            dart.dynamics.ActuatorType.FORCE if torque else dart.dynamics.ActuatorType.VELOCITY
        )
        for d in dofs:
            joint_of[d].setActuatorType(actuator)
        dofs_arr = np.array(dofs)
        q_min = np.array([skel.getPositionLowerLimit(d) for d in dofs])
        q_max = np.array([skel.getPositionUpperLimit(d) for d in dofs])
        limits = arm.limits
        if limits.velocity:
            dq_max = np.array(limits.velocity, dtype=float)
        else:
            dq_max = np.array([skel.getVelocityUpperLimit(d) for d in dofs])
            dq_max = np.where(
                np.isfinite(dq_max) & (dq_max > 0), dq_max, robot.default_velocity_limit
            )
        if limits.effort:
            effort_max = np.array(limits.effort, dtype=float)
        else:
            effort_max = np.array([skel.getForceUpperLimit(d) for d in dofs])
            effort_max = np.where(effort_max > 0, effort_max, np.inf)
        home = np.array(arm.home if len(arm.home) == len(dofs) else np.zeros(len(dofs)))
        outside = (home < q_min) | (home > q_max)
        if not check_home:
            home = np.clip(home, q_min, q_max)
        elif outside.any():
            i = int(np.argmax(outside))
            raise RobotError(
                f"{key}.home.{i}",
                f"{home[i]:.4f} rad is outside the joint's limits [{q_min[i]:.4f}, {q_max[i]:.4f}]",
            )
        result.append(
            DartArm(
                name=name,
                skeleton=skel,
                dofs=dofs_arr,
                tip=tip,
                racket=racket_bn,
                blade=blade,
                home=home,
                q_min=np.clip(q_min, -1e3, 1e3),
                q_max=np.clip(q_max, -1e3, 1e3),
                dq_max=dq_max,
                ddq_max=np.array(limits.acceleration, dtype=float),
                dddq_max=np.array(limits.jerk, dtype=float),
                effort_max=effort_max,
                jac_columns=columns,
            )
        )
    held, held_warnings = _hold_others(list(skeletons.values()), result, robot)
    return result, held, warnings + held_warnings
