import numpy as np

from tasks.geometry import pq_to_matrix
from tasks.robot import solve_ik


def _arm(env):
    u = env.unwrapped
    kin = u.agent.controller.controllers["arm"].kinematics
    lim = u.agent.robot.get_qlimits()[0].numpy()
    q0 = u.agent.robot.get_qpos()[0].numpy().astype(np.float64)
    return kin.pmodel, kin.end_link_idx, lim, q0


def _fk(pm, idx, q):
    pm.compute_forward_kinematics(q)
    p = pm.get_link_pose(idx)
    return pq_to_matrix(p.p, p.q)


def test_ik_reaches_a_reachable_target_within_limits(pnp_env):
    pnp_env.reset(seed=0)
    pm, idx, lim, q0 = _arm(pnp_env)
    q_goal = q0.copy()
    q_goal[:7] += np.array([0.2, -0.15, 0.1, 0.2, -0.1, 0.15, 0.3])
    T = _fk(pm, idx, q_goal)
    q, ok = solve_ik(pm, idx, T, q0, lim[:, 0], lim[:, 1], q0)
    assert ok
    assert np.all(q >= lim[:7, 0]) and np.all(q <= lim[:7, 1])
    assert np.allclose(_fk(pm, idx, np.concatenate([q, q0[7:]])), T, atol=5e-3)


def test_ik_reports_an_unreachable_target(pnp_env):
    pnp_env.reset(seed=0)
    pm, idx, lim, q0 = _arm(pnp_env)
    T = _fk(pm, idx, q0)
    T[:3, 3] += np.array([1.5, 0.0, 0.0])  # 1.5 m further than the arm reaches
    q, ok = solve_ik(pm, idx, T, q0, lim[:, 0], lim[:, 1], q0)
    assert not ok
    assert np.all(q >= lim[:7, 0]) and np.all(q <= lim[:7, 1])


def test_controller_counts_ik_failures(pnp_env):
    from tasks.geometry import ee_pose_action, inv

    pnp_env.reset(seed=0)
    u = pnp_env.unwrapped
    assert u.agent.ik_failures == 0
    T = inv(u.base_pose()) @ u.tcp_pose()
    pnp_env.step(ee_pose_action(T, 1.0))
    assert u.agent.ik_failures == 0
    T[:3, 3] += [2.0, 0, 0]
    pnp_env.step(ee_pose_action(T, 1.0))
    assert u.agent.ik_failures == 1
