import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks
from tasks.geometry import yaw_matrix

TASK = tasks.get_task("open_drawer")


@pytest.fixture(scope="module")
def drawer_env():
    env = gym.make(TASK.env_id, placement="id")
    yield env
    env.close()


def _check(env) -> bool:
    return bool(env.unwrapped.stage_checks()[0][0])


def _set_drawers(u, openings) -> None:
    u.cabinet.set_qpos(torch.tensor([openings], dtype=torch.float32))


def test_open_check_solved_and_unsolved(drawer_env):
    drawer_env.reset(seed=4)
    u = drawer_env.unwrapped
    travel = u.cabinet_spec.travel
    assert not _check(drawer_env), "closed at the start"
    top = [0.0, 0.0, 0.0]
    top[u._top_joint] = 0.7 * travel
    _set_drawers(u, top)
    assert _check(drawer_env), "top drawer 70 % out is open"
    top[u._top_joint] = 0.5 * travel
    _set_drawers(u, top)
    assert not _check(drawer_env), "50 % is not enough"
    lower = [travel] * 3
    lower[u._top_joint] = 0.0
    _set_drawers(u, lower)
    assert not _check(drawer_env), "only the top drawer counts"


def test_handle_key_is_the_top_drawers_bar(drawer_env):
    drawer_env.reset(seed=1)
    u = drawer_env.unwrapped
    spec = u.cabinet_spec
    T_cab = u.object_pose("cabinet")
    expected = (T_cab @ np.append(spec.handle_local(spec.n - 1), 1.0))[:3]
    assert np.allclose(u.object_pose("drawer_handle")[:3, 3], expected, atol=1e-4)
    openings = [0.0] * 3
    openings[u._top_joint] = 0.08
    _set_drawers(u, openings)
    moved = u.object_pose("drawer_handle")[:3, 3]
    assert np.allclose(moved, expected - 0.08 * T_cab[:3, 0], atol=1e-4), "pulled out along the cabinet's −x"
    assert np.allclose(u.object_pose("cabinet"), T_cab, atol=1e-5)


def test_keys_segmentation_and_shapes(drawer_env):
    drawer_env.reset(seed=2)
    u = drawer_env.unwrapped
    handle_ids, cabinet_ids = set(u.segmentation_ids("drawer_handle")), set(u.segmentation_ids("cabinet"))
    assert handle_ids and cabinet_ids and not handle_ids & cabinet_ids
    assert u.object_articulation["cabinet"] is u.cabinet and "drawer_handle" not in u.object_articulation
    assert u.symmetries == {"drawer_handle": "none", "cabinet": "none"}
    pts = u.model_points("drawer_handle", 2000)
    assert pts[:, 0].max() > u.cabinet_spec.depth, "the model is the whole top drawer, tray included"
    assert u.object_shapes["drawer_handle"].footprint_radius() < 0.08, "the table footprint is the handle's"


def test_reset_is_seeded_and_in_region(drawer_env):
    u = drawer_env.unwrapped
    region = u.placement_spec.regions["cabinet"]

    def placement(seed):
        drawer_env.reset(seed=seed)
        return u.placement.objects["cabinet"], u.object_pose("drawer_handle")

    (a, Ta), (b, Tb), (c, _) = placement(7), placement(7), placement(8)
    assert a == b and np.allclose(Ta, Tb)
    assert a != c
    for seed in range(5):
        assert region.in_id(*placement(seed)[0])
    env = gym.make(TASK.env_id, placement="ood")
    try:
        for seed in range(5):
            env.reset(seed=seed)
            assert region.is_ood(*env.unwrapped.placement.objects["cabinet"])
    finally:
        env.close()


def test_moving_the_cabinet_moves_the_handle(drawer_env):
    drawer_env.reset(seed=3)
    u = drawer_env.unwrapped
    T0, H0 = u.object_pose("cabinet"), u.object_pose("drawer_handle")
    T1 = T0.copy()
    T1[:3, :3] = yaw_matrix(np.deg2rad(30)) @ T0[:3, :3]
    T1[:2, 3] += [0.06, -0.04]
    u.set_object_pose("cabinet", T1)
    H1 = u.object_pose("drawer_handle")
    assert np.allclose(H1, T1 @ np.linalg.inv(T0) @ H0, atol=1e-4)
    assert not _check(drawer_env)


def _run_expert(replan: bool, shift=(0.0, 0.08), at_step: int = 8) -> bool:
    """One ID episode; the cabinet is moved (and turned 20°) mid-approach at ``at_step``."""
    env = gym.make(TASK.env_id, placement="id")
    try:
        env.reset(seed=0)
        u = env.unwrapped
        ex = TASK.make_expert(env, replan=replan)
        for t in range(u.max_steps):
            if t == at_step:
                T = u.object_pose("cabinet")
                T[:3, :3] = yaw_matrix(np.deg2rad(20)) @ T[:3, :3]
                T[:2, 3] += shift
                u.set_object_pose("cabinet", T)
            _, _, _, _, info = env.step(ex.act())
            if bool(info["success"][0]):
                return True
        return False
    finally:
        env.close()


def test_expert_follows_a_moved_cabinet():
    assert _run_expert(replan=True), "the re-planning expert follows the cabinet"
    assert not _run_expert(replan=False), "the open-loop plan misses the moved handle"
