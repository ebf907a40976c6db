"""The dashboard's parts that need no browser: typed entries, the status numbers, the replay
buffer and its file, the camera's framing, the layout of the controls."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from engine import presets
from engine.params import Params, leaves
from engine.params.tree import ParamErrors, from_dict, from_dict_all
from engine.simulation import Simulation
from webapp.controls import ADVANCED_ORDER, layout
from webapp.entry import EntryError, format_number, parse_number, parse_numbers
from webapp.replay import ReplayBuffer, ReplayError, read_npz, unpack
from webapp.scene import VIEW_FROM, frame_box, lane_label, pattern_box, ring_segments
from webapp.status import StatusModel, ball_rows, limit_row

# -- typed entries ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [("45", 45.0), (" -0.5 ", -0.5), ("1e5", 1e5), ("2.5E-3", 0.0025), ("1_000", 1000.0)],
)
def test_a_number_is_read_as_typed(text, value):
    assert parse_number(text) == value


@pytest.mark.parametrize(
    ("text", "why"),
    [("", "empty"), ("abc", "is not a number"), ("nan", "finite"), ("1e999", "finite")],
)
def test_text_that_is_not_a_number_says_why(text, why):
    with pytest.raises(EntryError, match=why):
        parse_number(text)


def test_whole_numbers_and_vectors():
    assert parse_number("3", integer=True) == 3 and parse_number("1e3", integer=True) == 1000
    with pytest.raises(EntryError, match="whole number"):
        parse_number("2.5", integer=True)
    assert parse_numbers("[0.55, 0.25 0.45]", 3) == (0.55, 0.25, 0.45)
    with pytest.raises(EntryError, match="x, y, z"):
        parse_numbers("1, 2", 3)


def test_numbers_are_shown_as_typed():
    assert [format_number(x) for x in (40.0, 1e5, 1e-6, 0.0027, 3, 1e8)] == [
        "40",
        "100000",
        "1e-6",
        "0.0027",
        "3",
        "1e8",
    ]


# -- the status -----------------------------------------------------------------------------------


@dataclasses.dataclass
class _Arm:
    qp_us: float


@dataclasses.dataclass
class _Snap:
    t: float
    qp: tuple[float, float] = (20.0, 20.0)
    warning: str = ""

    @property
    def arms(self):
        return (_Arm(self.qp[0]), _Arm(self.qp[1]))


@dataclasses.dataclass
class _St:
    state: str = "running"


def test_the_real_time_factor_is_smoothed_never_negative_and_says_when_behind():
    m = StatusModel()
    for k in range(40):  # 4 s of wall time, the engine at half speed
        m.record(_Snap(t=0.05 * k), _St(), wall=0.1 * k)
    rates = m.rates(speed=1.0)
    assert rates.rtf == pytest.approx(0.5) and rates.behind
    assert not m.rates(speed=0.5).behind
    m.record(_Snap(t=0.0), _St(), wall=4.1)  # a reset
    m.record(_Snap(t=0.01), _St(), wall=4.2)
    assert m.rates(speed=1.0).rtf is None  # a new window, not a negative rate


def test_qp_time_is_the_median_of_the_last_second():
    m = StatusModel()
    for k in range(20):
        qp = (76235.0, 20.0) if k == 15 else (20.0, 30.0)  # one spike
        m.record(_Snap(t=0.05 * k, qp=qp), _St(), wall=0.05 * k)
    assert m.qp_median() == (20.0, 30.0)


def test_a_warning_is_shown_for_a_while_with_its_age():
    m = StatusModel()
    m.record(_Snap(t=1.0, warning="t=1.00 s: ball 0 dropped"), _St(), wall=0.0)
    assert m.warning(3.0) == ("t=1.00 s: ball 0 dropped", 2.0)
    assert m.warning(20.0) is None


def test_the_status_counts_balls_against_lanes_and_limit_ticks():
    params = presets.load("three_ball_cascade")
    sim = Simulation(params)
    snap = sim.snapshot()
    rows = dict(
        ball_rows(
            snap, dataclasses.replace(params, balls=dataclasses.replace(params.balls, count=5))
        )
    )
    assert "only 3 lanes" in rows["**⚠ pattern**"]
    assert rows["balls"].startswith("0 in play of 5")
    assert limit_row(snap) == ("joint limits", "never over")
    over = dataclasses.replace(snap, limit_overs={"jerk": 4}, ticks=400, limit_fallbacks=2)
    name, text = limit_row(over)
    assert "⚠" in name and "jerk 4 (1 %)" in text and "braked 2 ticks" in text


# -- the replay buffer ----------------------------------------------------------------------------


def test_the_replay_keeps_the_last_minute_compactly_and_reads_back_what_it_wrote():
    sim = Simulation(presets.load("one_ball"))
    buf = ReplayBuffer(seconds=1.0, hz=20.0)
    params = sim.params
    kept = None
    for _ in range(300):  # 3 s of simulation, a snapshot every 10 ms
        sim.run(0.01)
        snap = sim.snapshot()
        if buf.record(snap, params):
            kept = snap
    assert len(buf) == buf.capacity == 21  # a frame per 50 ms, one second kept
    start, end = buf.span()
    assert end == kept.t and end - start == pytest.approx(1.0, abs=0.06)
    assert buf.nbytes() < 21 * 4000  # float32 arrays, a few kB a frame
    snap = kept
    shown = unpack(buf.at(end), snap.shapes, snap.world_version)
    assert np.allclose(shown.body_transforms, snap.body_transforms, atol=1e-5)
    assert [a.plan is None for a in shown.arms] == [a.plan is None for a in snap.arms]
    back_params, frames = read_npz(buf.to_npz())
    assert back_params == params and len(frames) == len(buf)
    assert np.array_equal(frames[-1].poses, buf.frames[-1].poses)
    assert frames[-1].paths.shape == buf.frames[-1].paths.shape


def test_the_replay_finds_the_last_drop_and_starts_again_at_a_reset():
    sim = Simulation(presets.load("one_ball"))
    buf = ReplayBuffer(seconds=5.0, hz=20.0)
    for k in range(60):
        sim.run(0.05)
        if k == 30:
            sim.drop_all()
        buf.record(sim.snapshot(), sim.params)
    t_drop = buf.last_drop()
    assert t_drop == pytest.approx(1.55, abs=0.051)
    sim.reset()
    buf.record(sim.snapshot(), sim.params)
    assert len(buf) == 1 and buf.last_drop() is None


def test_a_file_that_is_not_a_replay_is_refused_with_a_reason():
    for data in (b"not a zip", b"PK\x03\x04garbage"):
        with pytest.raises(ReplayError, match="not a replay file"):
            read_npz(data)


# -- the camera and the scene -----------------------------------------------------------------


@pytest.mark.parametrize("name", ["one_ball", "three_ball_cascade", "five_balls"])
def test_the_camera_frames_the_whole_pattern_with_the_left_arm_on_the_left(name):
    params = presets.load(name)
    lo, hi = pattern_box(params)
    apex = 9.81 * params.planner.flight_time_s**2 / 8 + params.planner.left[0].position[2]
    assert hi[2] > apex and lo[1] < -0.25 < 0.25 < hi[1]
    aspect, fov = 0.8, 0.6
    position, look_at = frame_box(lo, hi, aspect=aspect, fov=fov)
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    rel = corners - position
    depth = rel @ forward
    assert np.all(np.abs(rel @ up) / depth <= np.tan(fov / 2) + 1e-9)  # inside the picture
    assert np.all(np.abs(rel @ right) / depth <= np.tan(fov / 2) * aspect + 1e-9)
    left_arm = np.array(params.planner.left[1].position) - position
    assert left_arm @ right < 0  # the robot's left (y > 0) on the picture's left
    assert VIEW_FROM[0] < 0  # from behind the robot


def test_an_intercept_is_a_ring_across_its_normal_and_lanes_are_numbered_from_one():
    normal = np.array([0.0, 0.3, 0.95])
    segments = ring_segments(np.array([0.5, 0.2, 0.45]), normal, 0.03)
    points = segments.reshape(-1, 3) - [0.5, 0.2, 0.45]
    assert np.allclose(np.linalg.norm(points, axis=1), 0.03)
    assert np.allclose(points @ normal / np.linalg.norm(normal), 0.0, atol=1e-12)
    assert (lane_label(0, 0), lane_label(1, 2)) == ("L1", "R3")


# -- the controls' layout -------------------------------------------------------------------------


def test_the_layout_has_every_leaf_once_and_folds_advanced_fields_away():
    params = Params()
    folders, specs = layout(params)
    assert [s.leaf.key for s in specs] == [leaf.key for leaf in leaves(params)]
    by_id = {f.id: f for f in folders}
    for spec in specs:
        if spec.leaf.meta.advanced:
            assert by_id[spec.parent].label == "advanced"
            assert by_id[spec.parent].order == ADVANCED_ORDER and not by_id[spec.parent].expand
    assert by_id["planner.left.0"].label == "left b₁ (lane 1)"
    assert by_id["controller"].expand and not by_id["planner"].expand


# -- every bad key at once ------------------------------------------------------------------------


def test_a_tree_can_report_every_bad_key_at_once():
    data = {"controller": {"k1": 1e9, "w1": "x"}, "planner": {"alpha": 7}, "nope": 1}
    with pytest.raises(ParamErrors) as e:
        from_dict_all(Params, data)
    keys = [err.key for err in e.value.errors]
    assert sorted(keys) == ["controller.k1", "controller.w1", "nope", "planner.alpha"]
    assert "(and 3 more)" in e.value.message
    with pytest.raises(Exception) as first:  # the default API still stops at the first
        from_dict(Params, data)
    assert not isinstance(first.value, ParamErrors)
    assert from_dict_all(Params, {"controller": {"k1": 30}}).controller.k1 == 30.0
