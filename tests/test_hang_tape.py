import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from tasks.envs.hang_tape import HOLDS, Planner, nominal_in_hand, peg_frame, s_hang


@pytest.fixture(scope="module")
def tape_env():
    env = gym.make("SID-HangTape-v0", placement="id")
    yield env
    env.close()


def _checks(env):
    return [bool(c[0]) for c in env.unwrapped.stage_checks()]


def _hanging_pose(u, s_ax=None):
    """The tape hung on the peg: its mid-plane across the peg at s_ax, the hole's top on the peg."""
    ts, hs = u.tape_spec, u.hook_spec
    root, d, n = peg_frame(u.object_pose("hook"), hs)
    s_ax = s_hang(hs) if s_ax is None else s_ax
    z = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d[:2])  # ring axis horizontal, along the peg
    x = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    centre = root + s_ax * d - (ts.r_in - hs.peg_r - 0.001) * np.array([0, 0, 1.0])
    T[:3, 3] = centre - T[:3, :3] @ ts.centre
    return T


def _step(env, n, gripper=1.0):
    u = env.unwrapped
    info = None
    for _ in range(n):
        _, _, _, _, info = env.step(u.look_action(gripper))
    return info


def test_same_seed_same_placement(tape_env):
    u = tape_env.unwrapped
    tape_env.reset(seed=7)
    a = dict(u.placement.objects)
    tape_env.reset(seed=7)
    assert u.placement.objects == a
    tape_env.reset(seed=8)
    assert u.placement.objects != a
    reg = u.placement_spec.regions
    assert all(reg[k].in_id(*v) for k, v in a.items())
    (tx, ty, _), (hx, hy, _) = a["tape"], a["hook"]
    assert np.hypot(tx - hx, ty - hy) >= u.placement_spec.default_separation


def test_checks_are_false_at_the_start(tape_env):
    tape_env.reset(seed=1)
    _step(tape_env, 3)
    assert _checks(tape_env) == [False, False]


def test_grasp_check(tape_env):
    tape_env.reset(seed=2)
    u = tape_env.unwrapped
    T = u.object_pose("tape")
    T[2, 3] += 0.10  # lifted but not grasped (a mid-air teleport)
    u.set_object_pose("tape", T)
    assert not _checks(tape_env)[0]
    # the wall between the fingers of the hand at the look pose, the fingers closed on it
    tape_env.reset(seed=2)
    u.set_object_pose("tape", u.tcp_pose() @ nominal_in_hand(u.tape_spec, HOLDS[0]))
    q = u.agent.robot.get_qpos().clone()
    q[0, -2:] = 0.0072
    u.agent.robot.set_qpos(q)
    _step(tape_env, 10, gripper=-1.0)
    assert u.is_grasped("tape") and u.object_pose("tape")[2, 3] > 0.3
    assert _checks(tape_env)[0], "grasped, 35 cm above the table"


def test_hang_check_solved_and_unsolved(tape_env):
    tape_env.reset(seed=3)
    u = tape_env.unwrapped
    assert u.peg_through_hole() is False
    u.set_object_pose("tape", _hanging_pose(u))
    assert u.peg_through_hole()
    ok = False
    for _ in range(40):  # it settles on the peg
        _step(tape_env, 1)
        ok = ok or _checks(tape_env)[1]
    assert ok and _checks(tape_env)[1], "the tape hangs still on the peg"
    assert u.object_pose("tape")[2, 3] > 0.1
    # the same ring 8 cm beside the peg, level with it: the peg misses the hole
    T = _hanging_pose(u)
    _, d, _ = peg_frame(u.object_pose("hook"), u.hook_spec)
    T[:2, 3] += 0.08 * np.array([-d[1], d[0]]) / np.linalg.norm(d[:2])
    u.set_object_pose("tape", T)
    assert not u.peg_through_hole() and not _checks(tape_env)[1]
    # beyond the tip: the ring's plane does not cross the peg
    u.set_object_pose("tape", _hanging_pose(u, s_ax=u.hook_spec.peg_len + 0.05))
    assert not u.peg_through_hole()
    # hung on the peg but moving (mid-swing): not yet solved
    u.set_object_pose("tape", _hanging_pose(u))
    u.objects["tape"].set_angular_velocity(torch.tensor([[0.0, 0.0, 2.0]]))
    assert not u.tape_hanging()


def test_planner_reaches_the_nominal_placement():
    env = gym.make("SID-HangTape-v0", placement="nominal")
    env.reset(seed=0)
    u = env.unwrapped
    P = Planner(u)
    hold = HOLDS[0]
    fails, margin, _ = P.path_failures(P.q_look, [u.look_pose()] + P.hook_poses(u.object_pose("hook"), hold,
                                                                                nominal_in_hand(u.tape_spec, hold)))
    env.close()
    assert fails == 0 and margin > 0.1
