"""Any robot as its users have it: package:// meshes, joints outside the arms held, real
meshes for the dashboard, a home-pose helper, and the third-party robots shipped as presets."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from engine import presets
from engine.bounds import MAX_MESH_FACES
from engine.files import FileAccess, FileAccessError, example_robot_data_dir
from engine.home import find_home, targets, with_homes
from engine.meshes import decimate
from engine.params import HeldJoint, ParamError, Params, to_json, with_value
from engine.simulation import Simulation
from engine.world import World
from tests.cli import ROOT, juggle

ERD = example_robot_data_dir()
needs_erd = pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")

# An extra prismatic "gripper" on the flange and a revolute "head" on the base: joints
# outside the arm's chain. The head's limits exclude 0, so its default is clipped.
EXTRA = """
  <link name="finger"><inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://my_robot/meshes/finger.stl"/></geometry></visual>
  </link>
  <joint name="gripper" type="prismatic"><parent link="panda_flange"/><child link="finger"/>
    <origin xyz="0 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="10"/></joint>
  <link name="head"><inertial><mass value="1.0"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="head_pan" type="revolute"><parent link="panda_link0"/><child link="head"/>
    <origin xyz="0.2 0 0.3"/><axis xyz="1 0 0"/>
    <limit lower="0.3" upper="1.0" velocity="1" effort="10"/></joint>
</robot>"""


def make_package(root: Path, folder: str = "my_robot", name: str = "my_robot") -> Path:
    """A ROS-style package tree ``root/folder`` (``package.xml`` naming ``name``) holding a
    copy of the project's single-arm URDF with the extra joints; returns the URDF."""
    pkg = root / folder
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    (pkg / "package.xml").write_text(f"<package format='3'><name>{name}</name></package>")
    trimesh.creation.box(extents=(0.02, 0.01, 0.04)).export(pkg / "meshes" / "finger.stl")
    text = (ROOT / "static" / "panda_arm.urdf").read_text().replace("</robot>", EXTRA)
    text = text.replace("package://my_robot/", f"package://{name}/")
    urdf = pkg / "urdf" / "arm.urdf"
    urdf.write_text(text)
    return urdf


def on_urdf(urdf: str, params: Params | None = None, **robot) -> Params:
    """Both arms from two copies of ``urdf`` (the shipped robot's geometry and homes)."""
    p = params or Params()
    r = p.robot
    arms = {}
    for side, y in (("left", 0.32), ("right", -0.32)):
        arms[side] = replace(
            getattr(r, side),
            urdf=urdf,
            base_link="panda_link0",
            tip_link="panda_flange",
            mount_xyz=(0.0, y, 0.0),
        )
    return replace(p, robot=replace(r, **arms, **robot))


def joint_position(world: World, name: str) -> list[float]:
    out = []
    for skel in world.skeletons:
        j = skel.getJoint(name)
        if j is not None:
            out.append(float(skel.getPositions()[j.getIndexInSkeleton(0)]))
    return out


# -- package:// --------------------------------------------------------------------------------


def test_a_urdf_with_package_uris_in_a_package_tree_loads(tmp_path):
    urdf = make_package(tmp_path)
    access = FileAccess.with_dirs([str(tmp_path)])
    files = access.robot_files(str(urdf), key="robot.left.urdf")
    assert files.packages == {"my_robot": (tmp_path / "my_robot").resolve()}  # found upward
    world = World(on_urdf(str(urdf)), access)
    meshes = [s for s in world.shapes if s.kind == "mesh"]
    assert len(meshes) == 2  # the finger of each copy, drawn as instances of one part
    assert meshes[0].mesh_key == meshes[1].mesh_key
    np.testing.assert_allclose(np.ptp(meshes[0].vertices, axis=0), (0.02, 0.01, 0.04), atol=1e-6)


def test_a_package_is_found_by_its_package_xml_through_package_dirs_or_ros_package_path(
    tmp_path, monkeypatch
):
    ws = tmp_path / "ws"
    urdf = make_package(ws, folder="src_of_robot", name="robot_description")
    other = tmp_path / "elsewhere"  # the URDF away from its package: no upward search
    other.mkdir()
    shutil.copy(urdf, other / "arm.urdf")
    access = FileAccess.with_dirs([str(tmp_path)])
    with pytest.raises(FileAccessError) as e:
        access.robot_files(str(other / "arm.urdf"), key="robot.left.urdf")
    assert "package 'robot_description' not found" in e.value.message
    assert "searched" in e.value.message and f"the folders above {other}" in e.value.message
    found = access.robot_files(str(other / "arm.urdf"), key="k", package_dirs=[str(ws)])
    assert found.packages["robot_description"] == ws / "src_of_robot"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ws))
    found = access.robot_files(str(other / "arm.urdf"), key="k")
    assert found.packages["robot_description"] == ws / "src_of_robot"


def test_package_dirs_say_where_to_look_not_what_may_be_read(tmp_path):
    """A client that points robot.package_dirs elsewhere gets no file read from there."""
    make_package(tmp_path / "outside")
    allowed = tmp_path / "allowed"
    allowed.mkdir()
    urdf = allowed / "arm.urdf"
    shutil.copy(tmp_path / "outside" / "my_robot" / "urdf" / "arm.urdf", urdf)
    params = on_urdf(str(urdf), package_dirs=(str(tmp_path / "outside"),))
    with pytest.raises(FileAccessError) as e:
        World(params, FileAccess.with_dirs([str(allowed)]))
    assert e.value.key == "robot.left.urdf"
    assert "finger.stl" in e.value.message and "outside the allowed" in e.value.message
    World(params, FileAccess.with_dirs([str(allowed), str(tmp_path / "outside")]))


@needs_erd
def test_a_deleted_mesh_in_a_copy_of_a_package_tree_is_named(tmp_path):
    copy = tmp_path / "example-robot-data" / "robots" / "panda_description"
    shutil.copytree(ERD / "robots" / "panda_description", copy)
    urdf = copy / "urdf" / "panda.urdf"
    params = presets.load("panda_pair")
    r = params.robot
    params = replace(
        params,
        robot=replace(
            r, left=replace(r.left, urdf=str(urdf)), right=replace(r.right, urdf=str(urdf))
        ),
    )
    access = FileAccess.with_dirs([str(tmp_path)])
    # the copy's own tree is found above its URDF, before the installed package
    files = access.robot_files(str(urdf), key="robot.left.urdf")
    assert files.packages["example-robot-data"] == tmp_path / "example-robot-data"
    (copy / "meshes" / "visual" / "link3.dae").unlink()
    with pytest.raises(FileAccessError) as e:
        World(params, access)
    assert e.value.key == "robot.left.urdf"
    assert "link3.dae" in e.value.message and "does not exist" in e.value.message
    assert "example-robot-data" in e.value.message  # the package and where it was found


# -- joints outside the arms -------------------------------------------------------------------


def test_joints_outside_the_chains_stay_where_they_are_held_over_5_s(tmp_path):
    urdf = make_package(tmp_path)
    params = on_urdf(str(urdf), hold=(HeldJoint("gripper", 0.02),))
    params = with_value(params, "balls.count", 1)
    sim = Simulation(params, seed=1, access=FileAccess.with_dirs([str(tmp_path)]))
    w = sim.world
    assert any("gripper = 0.02 m" in t and "head_pan = 0.3 rad" in t for t in w.warnings)
    finger = [s.getBodyNode("finger") for s in w.skeletons]
    start = [f.getWorldTransform().translation().copy() for f in finger]
    sim.run(5.0)
    assert sim.metrics.hits > 0  # the arms really moved
    assert joint_position(w, "gripper") == [0.02, 0.02]
    assert joint_position(w, "head_pan") == [0.3, 0.3]  # 0, clipped into [0.3, 1.0]
    moved = [
        np.linalg.norm(f.getWorldTransform().translation() - p)
        for f, p in zip(finger, start, strict=True)
    ]
    assert min(moved) > 1e-3  # the finger rides on the arm, its joint does not slide


# -- validation --------------------------------------------------------------------------------


def _changed(**changes) -> Params:
    p = Params()
    out = p
    for key, value in changes.items():
        out = with_value(out, key.replace("__", "."), value)
    return out


@pytest.mark.parametrize(
    "changes, key, words",
    [
        ({"robot__left__tip_link": "right_flange"}, "robot.left.tip_link", "does not descend"),
        (
            {"robot__right__base_link": "left_link0", "robot__right__tip_link": "left_flange"},
            "robot.right.base_link",
            "shares joints",
        ),
        ({"robot__left__tip_link": "left_link5"}, "robot.left.tip_link", "at least 6"),
        ({"robot__left__home": [0.0] * 8}, "robot.left.home", "has 8 values"),
        ({"robot__hold": [{"name": "nowhere", "value": 0}]}, "robot.hold.0.name", "no joint"),
        (
            {"robot__hold": [{"name": "left_joint2", "value": 0}]},
            "robot.hold.0.name",
            "left arm's chain",
        ),
        (
            {"robot__left__urdf": "package://no_such_package/robot.urdf"},
            "robot.left.urdf",
            "not found",
        ),
    ],
)
def test_each_bad_robot_names_its_key(changes, key, words):
    with pytest.raises(ParamError) as e:
        World(_changed(**changes))
    assert e.value.key == key
    assert words in e.value.message


def test_a_hold_entry_listed_twice_is_refused():
    with pytest.raises(ParamError) as e:
        _changed(robot__hold=[{"name": "a", "value": 0}, {"name": "a", "value": 1}])
    assert e.value.key == "robot.hold.1.name"


def test_a_six_joint_arm_loads_with_a_warning():
    params = _changed(
        robot__left__tip_link="left_link6", robot__left__home=[0.3, 0.2, 0.0, -1.8, -1.1, 1.3]
    )
    world = World(params)
    assert [len(a.dofs) for a in world.arms] == [6, 7]
    assert any(
        "robot.left" in t and "6 joints" in t and "manipulability" in t for t in world.warnings
    )


# -- meshes for drawing ------------------------------------------------------------------------


def test_decimation_keeps_the_shape_within_the_budget():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    assert len(sphere.faces) > 20_000
    v, f = decimate(sphere.vertices, sphere.faces, 2000)
    assert 500 < len(f) <= 2000
    radius = np.linalg.norm(v, axis=1)
    assert radius.min() > 0.93 and radius.max() <= 1.0 + 1e-9


@needs_erd
def test_the_pandas_meshes_are_drawn_as_dart_loaded_them():
    world = World(presets.load("panda_pair"))
    meshes = [s for s in world.shapes if s.kind == "mesh"]
    assert {world.bodies[s.body].getName() for s in meshes} >= {
        f"panda_link{i}" for i in range(8)
    } | {"panda_hand", "panda_leftfinger"}
    for s in meshes:
        assert s.vertices.dtype == np.float32 and s.faces.dtype == np.uint32
        assert not s.vertices.flags.writeable and not s.faces.flags.writeable
        assert s.faces.max() < len(s.vertices)
    per_file: dict[str, int] = {}
    for key in {s.mesh_key for s in meshes}:
        part = next(s for s in meshes if s.mesh_key == key)
        per_file[key.split("|")[0]] = per_file.get(key.split("|")[0], 0) + len(part.faces)
    assert max(per_file.values()) <= MAX_MESH_FACES
    # the drawn parts of each visual fill DART's bounding box of that mesh (decimation moves
    # vertices into their cells' means: a few mm)
    for body in world.bodies:
        for sn in body.getShapeNodes():
            shape = sn.getShape()
            if not sn.hasVisualAspect() or shape.getType() != "MeshShape":
                continue
            b = world.bodies.index(body)
            mine = [s for s in meshes if s.body == b]
            v = np.concatenate([s.vertices for s in mine])
            box = shape.getBoundingBox()
            np.testing.assert_allclose(v.min(axis=0), box.getMin(), atol=0.006)
            np.testing.assert_allclose(v.max(axis=0), box.getMax(), atol=0.006)
    colors = {s.color for s in meshes}
    assert len(colors) >= 2  # white and dark parts, from the files' materials


# -- the home helper ---------------------------------------------------------------------------


def _lands_on_target(params: Params) -> None:
    homes = find_home(params)
    world = World(with_homes(params, homes))
    for arm, (p, n) in zip(world.arms, targets(params), strict=True):
        s = arm.read_state()
        assert np.linalg.norm(s.p_racket - p) < 0.002
        assert np.degrees(np.arccos(np.clip(s.normal @ n, -1, 1))) < 1.0
        margin = params.controller.joint_margin_rad
        assert np.all(s.q >= arm.q_min + margin) and np.all(s.q <= arm.q_max - margin)


def test_the_home_helper_lands_the_blade_on_the_target_on_the_shipped_robot():
    _lands_on_target(Params())


@needs_erd
def test_the_home_helper_lands_the_blade_on_the_target_on_the_example_robot_data_panda():
    _lands_on_target(presets.load("panda_pair"))


def test_robot_home_writes_only_where_presets_may_be_written(tmp_path):
    preset = tmp_path / "mine.json"
    preset.write_text(to_json(presets.load("one_ball")))
    r = juggle("robot", "home", str(preset), "--write", check=False)
    assert r.returncode == 2 and "outside the directories presets may be written" in r.stderr
    r = juggle("robot", "home", str(preset), "--write", "--allow-dir", str(tmp_path))
    printed = [json.loads(ln.split("=", 1)[1]) for ln in r.stdout.splitlines() if ".home =" in ln]
    data = json.loads(preset.read_text())
    assert [data["robot"]["left"]["home"], data["robot"]["right"]["home"]] == printed
    assert "wrote" in r.stdout


# -- the shipped third-party robots ------------------------------------------------------------


@needs_erd
@pytest.mark.parametrize("name", ["panda_pair", "baxter"])
def test_a_shipped_third_party_robot_juggles_one_ball_for_20_s(name):
    params = with_value(presets.load(name), "balls.count", 1)
    sim = Simulation(params, seed=2)
    sim.run(20.0)
    summary = sim.summary()
    assert summary["drops"] == 0 and summary["qp_failures"] == 0
    flight = params.planner.flight_time_s
    assert summary["hits"] >= 0.9 * 20.0 / flight  # one a flight, from the first at ~1 s
    assert summary["robot_warnings"]  # its held joints are listed


@needs_erd
def test_presets_validate_lists_the_held_joints():
    r = juggle("presets", "validate", str(ROOT / "presets" / "baxter.json"))
    assert "valid" in r.stdout
    assert "held" in r.stdout and "head_pan" in r.stdout
