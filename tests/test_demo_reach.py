"""experiments/demo_reach/demo_reach.py and bench.reach.targets_miss: the demos' object-relative path at a new
placement, and whether the arm's IK reaches it."""

from __future__ import annotations

import numpy as np
from experiment_loader import load_experiment

from tasks.geometry import so3_exp

dr = load_experiment("demo_reach")


def _pose(rotvec, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3_exp(np.asarray(rotvec, dtype=np.float64))
    T[:3, 3] = p
    return T


def test_moved_path_keeps_the_pose_relative_to_the_object_turned_about_its_axis():
    T_obj = _pose([0.1, -0.2, 0.7], [0.3, -0.1, 0.02])
    targets = np.stack([_pose([0.0, 3.0, 0.1 * k], [0.35 + 0.01 * k, -0.05, 0.2]) for k in range(4)])
    np.testing.assert_allclose(dr.moved_path(T_obj, T_obj, targets), targets, atol=1e-12)
    T_new = _pose([0.0, 0.0, -1.2], [0.1, 0.25, 0.02])
    for phi in (0.0, 0.8):
        moved = dr.moved_path(T_new, T_obj, targets, phi)
        # in the new object frame the path is the demo's object-relative path turned by phi about z
        np.testing.assert_allclose(np.linalg.inv(T_new) @ moved, dr.rot_z(phi) @ np.linalg.inv(T_obj) @ targets, atol=1e-12)
        # the distances from the object's axis and heights along it are unchanged
        rel_demo = (np.linalg.inv(T_obj) @ targets)[:, :3, 3]
        rel_new = (np.linalg.inv(T_new) @ moved)[:, :3, 3]
        np.testing.assert_allclose(np.linalg.norm(rel_new[:, :2], axis=1), np.linalg.norm(rel_demo[:, :2], axis=1), atol=1e-12)
        np.testing.assert_allclose(rel_new[:, 2], rel_demo[:, 2], atol=1e-12)
    assert np.linalg.norm(dr.moved_path(T_new, T_obj, targets, 0.8)[0, :3, 3] - dr.moved_path(T_new, T_obj, targets)[0, :3, 3]) > 0.01


def test_targets_miss_reaches_the_current_pose_and_misses_one_out_of_reach(pnp_env):
    from bench.reach import targets_miss
    from tasks.robot import IK_POS_TOL, IK_ROT_TOL

    pnp_env.reset(seed=0)
    u = pnp_env.unwrapped
    here = np.linalg.inv(u.base_pose()) @ u.tcp_pose()
    near = here.copy()
    near[:3, 3] += [0.03, -0.02, 0.02]
    far = here.copy()
    far[:3, 3] += [1.5, 0.0, 0.5]  # 1.5 m further out: beyond the Panda's ≈ 0.85 m reach
    (_, p0, r0), (_, p1, r1), (_, p2, _) = targets_miss(pnp_env, [("here", here), ("near", near), ("far", far)])
    assert p0 < IK_POS_TOL and r0 < IK_ROT_TOL and p1 < IK_POS_TOL and r1 < IK_ROT_TOL
    assert p2 > 0.5
    assert dr.worst_miss(pnp_env, np.stack([here, near]), u.agent.robot.get_qpos()[0].cpu().numpy())[0] < IK_POS_TOL
