import numpy as np
from scipy.spatial.transform import Rotation

from tasks.geometry import (
    action_to_ee_pose,
    ee_pose_action,
    inv,
    matrix_to_pose,
    nearest_heading,
    pose_to_matrix,
    pq_to_matrix,
    rot6d,
    rot6d_to_matrix,
    transform_points,
)


def _random_T(rng):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng.randint(1 << 30)).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def test_pose_matrix_round_trip():
    rng = np.random.RandomState(0)
    for _ in range(20):
        T = _random_T(rng)
        assert np.allclose(pose_to_matrix(matrix_to_pose(T)), T, atol=1e-5)


def test_quaternion_is_wxyz():
    # 90° about z: w = cos 45°, z = sin 45°
    T = pq_to_matrix([0, 0, 0], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    assert np.allclose(T[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-9)


def test_inverse_and_points():
    rng = np.random.RandomState(1)
    T = _random_T(rng)
    assert np.allclose(inv(T) @ T, np.eye(4), atol=1e-9)
    p = rng.normal(size=(5, 3))
    assert np.allclose(transform_points(inv(T), transform_points(T, p)), p, atol=1e-9)


def test_rot6d_round_trip():
    R = Rotation.random(10, random_state=3).as_matrix()
    assert np.allclose(rot6d_to_matrix(rot6d(R)), R, atol=1e-9)


def test_ee_pose_action_round_trip():
    rng = np.random.RandomState(2)
    for _ in range(10):
        T = _random_T(rng)
        a = ee_pose_action(T, -1.0)
        assert a.shape == (7,) and a[6] == -1.0
        assert np.allclose(action_to_ee_pose(a.astype(np.float64)), T, atol=1e-5)


def test_nearest_heading():
    assert np.isclose(nearest_heading(3.0, np.pi, 0.0), 3.0 - np.pi)
    assert np.isclose(nearest_heading(0.1, np.pi / 2, 1.5), 0.1 + np.pi / 2)
