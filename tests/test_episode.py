from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch

from baselines.expert import ExpertPolicy
from bench.episode import EpisodeContext, make_env, run_episode
from bench.seeding import episode_seed


def test_same_seed_same_episode():
    out = []
    for _ in range(2):
        env = make_env("pnp_box", "clutter", "workspace")
        seed = episode_seed("pnp_box", "clutter", "workspace", 0, 0)
        r = run_episode(env, ExpertPolicy("pnp_box"), EpisodeContext("pnp_box", "clutter", "workspace", 0, seed, env))
        out.append((r.success, r.steps, r.stage_steps, r.placement))
        env.close()
    assert out[0] == out[1]


def test_policy_exception_is_a_failed_episode_not_a_crash():
    class Broken:
        def reset(self, ctx):
            pass

        def act(self, obs):
            raise ValueError("boom")

    env = make_env("pnp_box", "id")
    r = run_episode(env, Broken(), EpisodeContext("pnp_box", "id", "id", 0, 1, env))
    env.close()
    assert not r.success and r.failure_reason.startswith("policy_error: ValueError: boom")


def test_episode_seeds_differ_by_stream_and_index():
    s = {episode_seed("pnp_box", "dynamic", st, i, 0) for st in ("id", "workspace") for i in range(10)}
    assert len(s) == 20
    assert episode_seed("pnp_box", "id", "id", 0, 0) != episode_seed("pnp_box", "id", "id", 0, 1000)


class _ScriptedStages(gym.Env):
    """A stand-in env whose stage checks follow a script, one row per step (the last row repeats)."""

    stages = ("open", "pick", "place")
    max_steps = 6
    object_keys = ()

    def __init__(self, rows):
        self.rows = rows
        self.agent = SimpleNamespace(ik_failures=0, robot=SimpleNamespace(get_qpos=lambda: torch.zeros(7)))
        self.placement = SimpleNamespace(objects={})
        self.t = 0

    def reset(self, seed=None, options=None):
        self.t = 0
        return np.zeros(1), {}

    def step(self, action):
        row = self.rows[min(self.t, len(self.rows) - 1)]
        self.t += 1
        flags = torch.tensor([row], dtype=torch.bool)
        return np.zeros(1), 0.0, False, False, {"stage_success": flags, "success": flags[:, -1]}


class _Idle:
    def reset(self, ctx):
        pass

    def act(self, obs):
        return np.zeros(1)


@pytest.mark.parametrize("task, rows, success, in_order, average_length, final_step", [
    ("pnp_box", [[1, 0, 0], [1, 1, 0], [1, 0, 1]], True, True, 3, 3),  # in order: a success at the final check
    ("pnp_box", [[0, 1, 0], [1, 0, 0], [1, 0, 1]], True, False, 1, 3),  # the goal reached out of order: the task is done
    ("pnp_box", [[1, 0, 0], [1, 1, 0], [1, 1, 0]], False, False, 2, None),  # never at the goal
    ("multi_pnp_box", [[1, 0, 0], [1, 1, 0], [1, 0, 1]], True, True, 3, 3),  # an ordered task, in order
    ("multi_pnp_box", [[0, 1, 0], [1, 0, 0], [1, 0, 1]], False, False, 1, 3),  # its order is part of the task
])
def test_success_is_the_final_check_and_stages_count_in_order(task, rows, success, in_order, average_length, final_step):
    env = _ScriptedStages(rows)
    r = run_episode(env, _Idle(), EpisodeContext(task, "id", "id", 0, 1, env))
    assert (r.success, r.in_order_success, r.average_length, r.final_state_step) == (success, in_order, average_length,
                                                                                     final_step)
    assert r.final_state_success == (final_step is not None) and r.to_dict()["final_state_success"] == r.final_state_success
    assert r.scoring == ("in-order" if task == "multi_pnp_box" else "final-state")
    assert r.steps == (3 if success else env.max_steps) and (r.failure_reason is None) == success
