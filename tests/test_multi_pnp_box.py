import gymnasium as gym
import numpy as np
import pytest
import torch

from tasks.envs.multi_pnp_box import SLOTS
from tasks.geometry import pq_to_matrix


@pytest.fixture(scope="module")
def env():
    e = gym.make("SID-MultiPnPBox-v0", placement="id")
    yield e
    e.close()


def _checks(env):
    return [bool(c[0]) for c in env.unwrapped.stage_checks()]


def _put_in_box(env, key):
    u = env.unwrapped
    sx, sy = SLOTS[key]
    u.set_object_pose(key, u.object_pose("box") @ pq_to_matrix([sx, sy, 0.012], [1, 0, 0, 0]))


def _settle(env, n=15):
    for _ in range(n):
        env.step(env.unwrapped.look_action())


def test_place_stages_count_in_order(env):
    env.reset(seed=4)
    u = env.unwrapped
    assert not any(_checks(env))
    u.box.set_qpos(torch.tensor([[np.deg2rad(100)]]))
    _put_in_box(env, "object_1")  # the second object first: no place stage is solved yet
    _settle(env)
    c = _checks(env)
    assert c[0] and not c[2] and not c[4] and not c[6]
    _put_in_box(env, "object_0")
    _settle(env)
    c = _checks(env)
    assert c[2] and c[4] and not c[6]
    _put_in_box(env, "object_2")
    _settle(env)
    assert _checks(env)[6]
