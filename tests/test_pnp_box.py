import numpy as np
import torch

from tasks.geometry import pq_to_matrix


def _checks(env):
    return [bool(c[0]) for c in env.unwrapped.stage_checks()]


def _settle(env, n=15):
    u = env.unwrapped
    for _ in range(n):
        env.step(u.look_action())


def test_open_box_check(pnp_env):
    pnp_env.reset(seed=5)
    u = pnp_env.unwrapped
    assert not _checks(pnp_env)[0]
    u.box.set_qpos(torch.tensor([[np.deg2rad(80)]]))
    assert _checks(pnp_env)[0]
    u.box.set_qpos(torch.tensor([[np.deg2rad(60)]]))
    assert not _checks(pnp_env)[0]


def test_place_check_solved_and_unsolved(pnp_env):
    pnp_env.reset(seed=5)
    u = pnp_env.unwrapped
    u.box.set_qpos(torch.tensor([[np.deg2rad(100)]]))
    T_box = u.object_pose("box")
    inside = T_box @ pq_to_matrix([0.0, 0.0, 0.02], [1, 0, 0, 0])
    u.set_object_pose("object", inside)
    _settle(pnp_env)
    assert _checks(pnp_env)[2], "object resting inside the open box must count as placed"
    beside = T_box @ pq_to_matrix([0.0, u.box_spec.outer_half[1] + 0.05, 0.001], [1, 0, 0, 0])
    u.set_object_pose("object", beside)
    _settle(pnp_env)
    assert not _checks(pnp_env)[2]
    u.set_object_pose("object", inside)
    u.box.set_qpos(torch.tensor([[0.0]]))  # inside but the flap closed over it: not a solved state
    assert not _checks(pnp_env)[2]


def test_pick_check_needs_grasp_and_lift(pnp_env):
    import tasks

    pnp_env.reset(seed=2)
    u = pnp_env.unwrapped
    T = u.object_pose("object")
    T[2, 3] += 0.10  # lifted but not grasped (mid-air teleport)
    u.set_object_pose("object", T)
    assert not _checks(pnp_env)[1]
    pnp_env.reset(seed=2)
    ex = tasks.get_task("pnp_box").make_expert(pnp_env)
    for _ in range(400):
        _, _, _, _, info = pnp_env.step(ex.act())
        if ex.phase.name == "return_1":
            break
    assert ex.phase.name == "return_1"
    assert _checks(pnp_env)[1], "grasped and lifted by the expert"


def test_the_contact_shortcut_answers_as_maniskills_is_grasping(pnp_env):
    """`is_grasped` skips ManiSkill's force test when a finger does not touch the object: along an
    expert episode (free, pushed, grasped, released) both answer the same at every step."""
    import tasks

    pnp_env.reset(seed=2)
    u = pnp_env.unwrapped
    ex = tasks.get_task("pnp_box").make_expert(pnp_env)
    seen = set()
    for _ in range(260):
        for key in u.object_keys:
            ours = u.is_grasped(key)
            assert ours == bool(u.agent.is_grasping(u.objects[key]).any()), (key, ex.phase.name)
            seen.add((key, ours))
        pnp_env.step(ex.act())
        if ex.done:
            break
    assert ("object", True) in seen and ("object", False) in seen


def test_the_expert_push_is_reachable_where_the_reach_rule_keeps_the_box(pnp_env):
    """The rule (tasks.box.FlapReach) agrees with the controller's IK: at a box it keeps, at the far
    edge of what it keeps, every push target is reached within IK tolerance; at one it refuses, the
    push's end is centimetres out of reach (the expert then only opens the flap against its limit)."""
    import tasks
    from bench.reach import path_miss
    from tasks.base import ROBOT_BASE
    from tasks.box import BoxSpec, flap_reach
    from tasks.regions import Placement
    from tasks.robot import IK_POS_TOL

    u = pnp_env.unwrapped
    rule = flap_reach(BoxSpec(), ROBOT_BASE[:2])
    misses = {}
    for box in ((0.053, 0.088, -0.75), (0.0548, 0.2248, 0.5575)):  # kept (ood trial 30) | refused (trial 16)
        pnp_env.reset(seed=0)
        objs = {"box": box, "object": u.placement.objects["object"]}
        u._place_objects(Placement(objs, u.placement.look_offset, "ood"), np.random.RandomState(0))
        ex = tasks.get_task("pnp_box").make_expert(pnp_env)
        misses[rule({"box": box})] = max(m[1] for m in path_miss(pnp_env, ex, "flap_"))
    assert misses[True] < IK_POS_TOL
    assert misses[False] > 0.05
