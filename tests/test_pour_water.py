import gymnasium as gym
import numpy as np
import pytest

import tasks
from tasks.geometry import pq_to_matrix, yaw_matrix


@pytest.fixture(scope="module")
def pour_env():
    env = gym.make("SID-PourWater-v0", placement="id")
    yield env
    env.close()


def _checks(env):
    return [bool(c[0]) for c in env.unwrapped.stage_checks()]


def _settle(env, n=10):
    u = env.unwrapped
    for _ in range(n):
        env.step(u.look_action())


def test_initial_state(pour_env):
    pour_env.reset(seed=4)
    u = pour_env.unwrapped
    assert u.water_in_teapot().all(), "every sphere starts inside the pot"
    _settle(pour_env)
    assert u.water_in_teapot().all(), "and stays there once settled"
    assert not u.water_in_cup().any()
    assert _checks(pour_env) == [False, False]
    T_pot, T_cup = u.object_pose("teapot"), u.object_pose("cup")
    assert np.hypot(*(T_pot[:2, 3] - T_cup[:2, 3])) >= u.placement_spec.separation("teapot", "cup")


def test_same_seed_same_placement(pour_env):
    u = pour_env.unwrapped

    def snap(seed):
        pour_env.reset(seed=seed)
        return dict(u.placement.objects), u.water_positions()

    a, wa = snap(7)
    b, wb = snap(7)
    c, _ = snap(8)
    assert a == b and np.allclose(wa, wb)
    assert a != c


def test_pour_check(pour_env):
    pour_env.reset(seed=1)
    u = pour_env.unwrapped
    cs, n = u.cup_spec, len(u.water)
    need = int(np.ceil(u.water_spec.pour_fraction * n))
    T_cup = u.object_pose("cup")
    r = u.water_spec.radius
    # spheres stacked inside the cup, the rest left on the table beside it
    slots = [(x, y, cs.bottom + r + 0.002 + k * 2.2 * r) for k in range(4) for x in (-0.015, 0.015) for y in (-0.015, 0.015)]
    outside = T_cup[:3, 3] + np.array([0.0, cs.r_out + 0.03, r])

    def fill(k):
        for i, ball in enumerate(u.water):
            p = (T_cup @ np.append(slots[i], 1.0))[:3] if i < k else outside + np.array([0.0, 0.013 * i, 0.0])
            u._set_actor_pose(ball, p)

    fill(need)
    assert u.water_in_cup().sum() == need
    assert _checks(pour_env)[1], "≥ 60 % of the water in the cup is a pour"
    fill(need - 1)
    assert not _checks(pour_env)[1]
    # above the rim is not in the cup
    fill(0)
    for ball in u.water[:need]:
        u._set_actor_pose(ball, T_cup[:3, 3] + np.array([0.0, 0.0, cs.height + 0.02]))
    assert not _checks(pour_env)[1]


def test_teleported_teapot_carries_its_water(pour_env):
    pour_env.reset(seed=2)
    u = pour_env.unwrapped
    _settle(pour_env, 5)
    T0 = u.object_pose("teapot")
    local0 = (u.water_positions() - T0[:3, 3]) @ T0[:3, :3]
    T1 = T0.copy()
    T1[:3, :3] = yaw_matrix(np.deg2rad(30)) @ T0[:3, :3]
    T1[:2, 3] += (0.06, -0.04)
    u.set_object_pose("teapot", T1)
    local1 = (u.water_positions() - T1[:3, 3]) @ T1[:3, :3]
    assert np.allclose(local0, local1, atol=1e-4)
    _settle(pour_env, 5)
    assert u.water_in_teapot().all()


def test_grasp_check_needs_grasp_and_lift(pour_env):
    pour_env.reset(seed=3)
    u = pour_env.unwrapped
    T = u.object_pose("teapot")
    T = T @ pq_to_matrix([0, 0, 0.10], [1, 0, 0, 0])  # lifted but not grasped (mid-air teleport)
    u.set_object_pose("teapot", T)
    assert not _checks(pour_env)[0]
    pour_env.reset(seed=3)
    ex = tasks.get_task("pour_water").make_expert(pour_env)
    for _ in range(200):
        pour_env.step(ex.act())
        if ex.phase.name == "return_0":
            break
    assert ex.phase.name == "return_0"
    assert _checks(pour_env)[0], "grasped by the bar and lifted by the expert"
    assert u.water_in_teapot().all(), "no water spilled while lifting"
