"""hang_cup: the stage checks on constructed states, the placement's determinism and the geometry."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tasks  # noqa: F401  (registers the envs)
from tasks.envs.hang_cup import GRIP_DEPTH, HANG_S, HangCupEnv
from tasks.expert import GRIPPER_CLOSED, GRIPPER_OPEN
from tasks.geometry import ee_pose_action, inv, look_down, yaw_matrix


@pytest.fixture(scope="module")
def env():
    e = gym.make("SID-HangCup-v0", placement="id")
    yield e
    e.close()


def _checks(u) -> list[bool]:
    return [bool(c[0]) for c in u.stage_checks()]


def _hold(env, T_tcp, gripper, n, each=None):
    u = env.unwrapped
    a = ee_pose_action(inv(u.base_pose()) @ T_tcp, gripper)
    for _ in range(n):
        if each is not None:
            each()
        env.step(a)


def test_initial_state_solves_nothing(env):
    for seed in (0, 1, 2):
        env.reset(seed=seed)
        assert _checks(env.unwrapped) == [False, False]


def test_same_seed_same_placement():
    e = gym.make("SID-HangCup-v0", placement="workspace")
    try:
        e.reset(seed=7)
        a = e.unwrapped.placement.objects
        e.reset(seed=7)
        b = e.unwrapped.placement.objects
        e.reset(seed=8)
        c = e.unwrapped.placement.objects
    finally:
        e.close()
    assert a == b
    assert a != c
    spec = HangCupEnv.placement_spec
    for key, (x, y, yaw) in a.items():
        assert spec.regions[key].in_workspace(x, y, yaw)
    assert np.hypot(a["mug"][0] - a["rack"][0], a["mug"][1] - a["rack"][1]) >= spec.separation("mug", "rack")


def test_grasp_check_on_a_constructed_grasp(env):
    env.reset(seed=0)
    u = env.unwrapped
    ms = u.mug_spec
    T_tcp = u.tcp_pose()
    G = np.eye(4)  # the TCP in the mug's frame: top-down over the wall at local +y, TCP x ∥ mug x
    G[:3, :3] = look_down(0.0)
    G[:3, 3] = (0.0, ms.r_mid, ms.height - GRIP_DEPTH)
    T_mug = T_tcp @ inv(G)
    _hold(env, T_tcp, GRIPPER_CLOSED, 8, each=lambda: u.set_object_pose("mug", T_mug))  # held there while closing
    _hold(env, T_tcp, GRIPPER_CLOSED, 10)
    assert u.object_pose("mug")[2, 3] > 0.2
    assert _checks(u) == [True, False]
    _hold(env, T_tcp, GRIPPER_OPEN, 10)  # released: it falls
    assert _checks(u)[0] is False


def _hung_pose(u) -> np.ndarray:
    """The mug with its handle's top bar on the peg, turned about the hole's axis so that its centre
    of mass lies below the bar (where it comes to rest)."""
    ms, rs = u.mug_spec, u.rack_spec
    T_r = u.object_pose("rack")
    d = T_r[:3, :3] @ rs.axis_dir
    peg_yaw = float(np.arctan2(d[1], d[0]))
    pivot = np.array([ms.hole_centre[0], 0.0, ms.hole_z[1]])
    c = u._mug_com - pivot
    beta = float(np.arctan2(c[0], -c[2]))  # about mug y: brings the com straight below the pivot
    Ry = np.array([[np.cos(beta), 0, np.sin(beta)], [0, 1, 0], [-np.sin(beta), 0, np.cos(beta)]])
    R = yaw_matrix(peg_yaw - np.pi / 2) @ Ry
    assert (R @ c)[2] < 0 and abs((R @ c)[0]) < 1e-9 and abs((R @ c)[1]) < 1e-9
    top = (T_r @ np.append(rs.axis_point(HANG_S), 1.0))[:3] + np.array([0, 0, rs.peg_r / np.cos(rs.tilt) + 0.002])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = top - R @ pivot
    return T


def test_hang_check_on_a_constructed_hanging_mug(env):
    env.reset(seed=0)
    u = env.unwrapped
    T_hung = _hung_pose(u)
    u.set_object_pose("mug", T_hung)
    assert u.peg_through_handle()
    look = u.look_pose()
    _hold(env, look, GRIPPER_OPEN, 60)
    assert u.peg_through_handle()
    assert u.object_pose("mug")[2, 3] > 0.1
    assert _checks(u) == [False, True]


def test_hang_check_rejects_a_swinging_mug_and_a_mug_on_the_table(env):
    env.reset(seed=0)
    u = env.unwrapped
    T = _hung_pose(u)
    # the mug upright with its hole on the peg (how the expert releases it): through the loop, but
    # not in equilibrium; it swings down
    ms, rs = u.mug_spec, u.rack_spec
    T_r = u.object_pose("rack")
    d = T_r[:3, :3] @ rs.axis_dir
    R = yaw_matrix(float(np.arctan2(d[1], d[0])) - np.pi / 2)
    hole = (T_r @ np.append(rs.axis_point(HANG_S), 1.0))[:3]
    T_up = np.eye(4)
    T_up[:3, :3] = R
    T_up[:3, 3] = hole - R @ ms.hole_centre
    u.set_object_pose("mug", T_up)
    assert u.peg_through_handle()
    assert u.mug_hanging() is False
    env.step(ee_pose_action(inv(u.base_pose()) @ u.look_pose(), GRIPPER_OPEN))
    assert u.mug_hanging() is False
    # a hanging pose far below the peg: not through the loop
    T_low = T.copy()
    T_low[2, 3] -= 0.15
    u.set_object_pose("mug", T_low)
    assert not u.peg_through_handle()
    assert u.mug_hanging() is False


def test_the_peg_fits_through_the_handle():
    ms, rs = HangCupEnv.mug_spec, HangCupEnv.rack_spec
    width = ms.hole_x[1] - ms.hole_x[0]
    height = ms.hole_z[1] - ms.hole_z[0]
    assert width > 2 * rs.knob_r + 0.006  # the knob passes the loop with ≥ 3 mm each side
    assert height > 2 * rs.knob_r + 2 * ms.handle_half_y * np.tan(rs.tilt) + 0.01
    assert rs.tilt >= np.deg2rad(15) and rs.tilt <= np.deg2rad(30)
