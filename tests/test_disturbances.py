import numpy as np

from baselines.expert import ExpertPolicy
from bench.episode import make_env
from bench.seeding import episode_seed


def _run_until_fired(task, index, stream="workspace", max_steps=600):
    env = make_env(task, "dynamic", stream)
    seed = episode_seed(task, "dynamic", stream, index, 0)
    _, info = env.reset(seed=seed, options={"episode_index": index})
    u = env.unwrapped
    assert info["disturbance"]["fired"] is False
    case = env.cases[index % len(env.cases)]
    policy = ExpertPolicy(task)

    class Ctx:
        pass

    ctx = Ctx()
    ctx.env = env
    policy.reset(ctx)
    before = None
    for t in range(max_steps):  # noqa: B007 (t is returned)
        before = u.object_pose(case.object_key)
        _, _, _, _, info = env.step(policy.act(None)["action"])
        if info["disturbance"]["fired"]:
            break
    return env, case, info, before, t


def test_displacement_fires_at_its_trigger_and_moves_the_target():
    env, case, info, before, t = _run_until_fired("pnp_box", 0)
    u = env.unwrapped
    rec = info["disturbance"]
    assert rec["fired"] and rec["case"] == case.name == "displace_object"
    # trigger held from sim state: the box was open and the TCP within range of the object
    assert np.linalg.norm(u.tcp_pose()[:2, 3] - before[:2, 3]) < case.trigger.distance + 0.02
    assert case.distance[0] - 1e-6 <= rec["distance"] <= case.distance[1] + 1e-6
    for _ in range(case.duration):  # applied over `duration` steps, then left alone
        env.step(u.look_action())
    moved = np.linalg.norm(u.object_pose(case.object_key)[:2, 3] - before[:2, 3])
    assert abs(moved - rec["distance"]) < 0.02
    env.close()


def test_receiver_move_fires_after_the_grasp():
    env, case, info, before, t = _run_until_fired("pnp_box", 2)
    u = env.unwrapped
    rec = info["disturbance"]
    assert rec["fired"] and rec["object_key"] == "box"
    assert u.is_grasped("object")  # post-contact: the target is in the hand, the box moves
    env.close()


def test_same_episode_same_disturbance():
    recs = []
    for _ in range(2):
        env, case, info, before, t = _run_until_fired("pnp_box", 1)
        recs.append((info["disturbance"], t))
        env.close()
    assert recs[0] == recs[1]
