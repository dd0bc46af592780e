"""Contract tests run on every registered task."""

import gymnasium as gym
import numpy as np
import pytest

import tasks
from baselines.expert import ExpertPolicy
from bench.episode import EpisodeContext, make_env, run_episode
from bench.seeding import episode_seed
from tasks.base import SYMMETRIES
from tasks.perception import segment_counts

TASK_IDS = sorted(tasks.TASKS)


@pytest.fixture(scope="module", params=TASK_IDS)
def task_env(request):
    info = tasks.get_task(request.param)
    env = gym.make(info.env_id, placement="ood")
    yield request.param, env
    env.close()


def test_declarations(task_env):
    task, env = task_env
    u = env.unwrapped
    assert u.stages and all(s.object_key in u.objects for s in u.stages)
    assert set(u.symmetries) >= {s.object_key for s in u.stages}
    assert set(u.symmetries.values()) <= set(SYMMETRIES)
    assert len(u.disturbance_cases) >= 2
    assert all(c.duration >= 5 for c in u.disturbance_cases)
    assert u.max_steps == gym.spec(tasks.get_task(task).env_id).max_episode_steps
    env.reset(seed=0)
    for key in u.object_keys:
        assert u.segmentation_ids(key)
        T = u.object_pose(key)
        assert T.shape == (4, 4) and np.allclose(T[3], [0, 0, 0, 1])


def test_reset_is_deterministic(task_env):
    task, env = task_env
    u = env.unwrapped

    def snapshot(seed):
        env.reset(seed=seed)
        return {k: u.object_pose(k) for k in u.object_keys}, u.agent.robot.get_qpos().numpy().copy()

    a, qa = snapshot(11)
    b, qb = snapshot(11)
    c, _ = snapshot(12)
    assert all(np.allclose(a[k], b[k]) for k in a) and np.allclose(qa, qb)
    assert not all(np.allclose(a[k], c[k]) for k in a)


def test_stage_checks_are_false_at_the_start(task_env):
    task, env = task_env
    env.reset(seed=3)
    _, _, _, _, info = env.step(env.unwrapped.look_action())
    assert not info["stage_success"][0].any()
    assert not info["success"][0]


def test_wrist_view_at_the_look_pose(task_env):
    """≥ 300 points of every stage's object and the gripper fingers in the wrist view (OOD look pose)."""
    task, env = task_env
    u = env.unwrapped
    for seed in (0, 1):
        env.reset(seed=seed)
        counts = segment_counts(env)
        for s in u.stages:
            assert counts[s.object_key] >= 300, (seed, s.object_key, counts)
        assert counts["gripper"] > 0


@pytest.mark.parametrize("task", TASK_IDS)
def test_expert_smoke_in_ood(task):
    """The expert solves a seeded OOD episode (the 95 % figure is measured by `bench run`)."""
    env = make_env(task, "ood")
    seed = episode_seed(task, "ood", "ood", 0, 0)
    r = run_episode(env, ExpertPolicy(task), EpisodeContext(task, "ood", "ood", 0, seed, env))
    env.close()
    assert r.success, r
    assert r.average_length == len(r.stage_success)
