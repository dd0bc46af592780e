"""Simulator probes of SID's learned and geometric parts (tests and experiments/sid_id_head/sid_id_head.py): put the
arm kinematically at a perturbed EE pose (no physics step) and look through the wrist camera."""

from __future__ import annotations

import numpy as np
import torch

from tasks.geometry import inv
from tasks.robot import solve_ik


def set_tcp_kinematic(env, T_world_tcp: np.ndarray, carry: str | None = None) -> bool:
    """Move the arm (joint positions only, no physics step) so that its TCP is at ``T_world_tcp``;
    ``carry``: an object key held in the hand that moves along rigidly. Returns whether IK reached it."""
    u = env.unwrapped
    kin = u.agent.controller.controllers["arm"].kinematics
    q = u.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
    lim = u.agent.robot.get_qlimits()[0].cpu().numpy()
    T_tcp_obj = inv(u.tcp_pose()) @ u.object_pose(carry) if carry else None
    q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, inv(u.base_pose()) @ T_world_tcp, q, lim[:, 0], lim[:, 1], q, iters=300)
    u.agent.robot.set_qpos(torch.tensor(np.concatenate([q_arm, q[7:]]), dtype=torch.float32)[None])
    if carry:
        u.set_object_pose(carry, u.tcp_pose() @ T_tcp_obj)
    return bool(ok) and np.allclose(u.tcp_pose()[:3, 3], T_world_tcp[:3, 3], atol=2e-3)
