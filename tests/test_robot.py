"""Any URDF: one file holding both arms, or two copies of one arm file."""

from dataclasses import replace

import numpy as np
import pytest

from engine.params import ArmParams, ParamError, Params
from engine.world import World


def two_copies(params: Params) -> Params:
    """The same robot from two copies of the single-arm URDF."""
    r = params.robot
    left = replace(
        r.left,
        urdf="static/panda_arm.urdf",
        base_link="panda_link0",
        tip_link="panda_flange",
        mount_xyz=(0.0, 0.32, 0.0),
    )
    right = replace(
        r.right,
        urdf="static/panda_arm.urdf",
        base_link="panda_link0",
        tip_link="panda_flange",
        mount_xyz=(0.0, -0.32, 0.0),
    )
    return replace(params, robot=replace(r, left=left, right=right))


def test_one_file_with_both_arms_loads_one_skeleton():
    w = World(Params())
    assert len(w.skeletons) == 1
    assert [len(a.dofs) for a in w.arms] == [7, 7]
    assert set(w.arms[0].dofs).isdisjoint(w.arms[1].dofs)


def test_two_copies_of_one_arm_give_the_same_robot():
    dual = World(Params())
    copies = World(two_copies(Params()))
    assert len(copies.skeletons) == 2
    for a, b in zip(dual.arms, copies.arms, strict=True):
        sa, sb = a.read_state(), b.read_state()
        np.testing.assert_allclose(sa.p_racket, sb.p_racket, atol=1e-9)
        np.testing.assert_allclose(sa.R_racket, sb.R_racket, atol=1e-9)
        np.testing.assert_allclose(sa.J, sb.J, atol=1e-9)
        np.testing.assert_allclose(sa.q_min, sb.q_min)
        np.testing.assert_allclose(sa.dq_max, sb.dq_max)


def test_velocity_limits_are_the_panda_ones():
    w = World(Params())
    for arm in w.arms:
        np.testing.assert_allclose(arm.dq_max, [2.175] * 4 + [2.61] * 3)


def test_racket_is_face_up_at_home():
    w = World(Params())
    for arm, pts in zip(w.arms, (Params().planner.left, Params().planner.right), strict=True):
        s = arm.read_state()
        assert s.normal[2] > 0.9
        assert np.linalg.norm(s.p_racket[:2] - np.array(pts[1].position[:2])) < 0.02


@pytest.mark.parametrize(
    "change, key",
    [
        ({"urdf": "static/missing.urdf"}, "robot.left.urdf"),
        ({"tip_link": "nowhere"}, "robot.left.tip_link"),
        ({"base_link": "nowhere"}, "robot.left.base_link"),
        ({"home": (0.0,) * 6}, "robot.left.home"),
        ({"home": (0.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0)}, "robot.left.home.3"),
    ],
)
def test_bad_robot_description_names_the_key(change, key):
    p = Params()
    left: ArmParams = replace(p.robot.left, **change)
    p = replace(p, robot=replace(p.robot, left=left))
    with pytest.raises(ParamError) as e:
        World(p)
    assert e.value.key == key
