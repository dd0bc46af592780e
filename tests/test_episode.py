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
