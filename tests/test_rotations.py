"""The one rotations module, shared by the engine and the dashboard."""

import math

import numpy as np

from engine.rotations import (
    quat_between,
    quat_from_matrices,
    quat_z_axis,
    quat_z_to,
    rotate_towards,
    rpy_matrix,
)


def matrix_of(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_quaternions_of_matrices_round_trip_one_and_many():
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(20, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    Rs = np.array([matrix_of(q) for q in qs])
    got = quat_from_matrices(Rs)
    for a, b in zip(got, qs, strict=True):
        assert np.allclose(a, b) or np.allclose(a, -b)
    single = quat_from_matrices(Rs[3])
    assert single.shape == (4,) and np.allclose(single, got[3])


def test_the_rotation_taking_z_to_a_direction_has_that_direction_as_its_z_axis():
    rng = np.random.default_rng(1)
    for n in [*rng.normal(size=(10, 3)), np.array([0.0, 0.0, -1.0]), np.array([0.0, 0, 3.0])]:
        q = quat_z_to(n)
        np.testing.assert_allclose(quat_z_axis(q), n / np.linalg.norm(n), atol=1e-12)
        np.testing.assert_allclose(matrix_of(q)[:, 2], n / np.linalg.norm(n), atol=1e-12)


def test_quat_between_is_the_shortest_rotation():
    a = np.array([1.0, 0.0, 0.0])
    b = np.array([0.0, 1.0, 0.0])
    q = quat_between(a, b)
    np.testing.assert_allclose(matrix_of(q) @ a, b, atol=1e-12)
    np.testing.assert_allclose(q, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    opposite = quat_between(a, -a)
    np.testing.assert_allclose(matrix_of(opposite) @ a, -a, atol=1e-12)


def test_rpy_is_the_urdf_convention():
    r, p, y = 0.3, -0.2, 1.1
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_matrix((r, p, y)), Rz @ Ry @ Rx, atol=1e-12)


def test_rotate_towards_limits_the_angle():
    a = np.array([0.0, 0.0, 1.0])
    b = np.array([1.0, 0.0, 0.0])
    limited, was = rotate_towards(b, a, math.radians(30))
    assert was
    assert math.isclose(math.degrees(math.acos(float(limited @ a))), 30.0, abs_tol=1e-9)
    inside = np.array([math.sin(0.5), 0.0, math.cos(0.5)])
    same, was = rotate_towards(inside, a, math.radians(60))
    assert not was and same is inside
