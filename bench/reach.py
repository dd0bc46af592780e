"""Is a task's expert path within the arm's reach? A kinematic check with the controller's own IK.

Used by ``scripts/reach_check.py`` (per-episode report) and the placement-rule tests: a region is
"reachable" (DESIGN.md §6) when the expert's planned targets are, not only when the expert
eventually succeeds by pressing against its reach limit.
"""

from __future__ import annotations

import numpy as np


def path_miss(env, expert, prefix: str) -> list[tuple[str, float, float]]:
    """(phase name, position miss m, rotation miss rad) of the nearest reachable configuration for
    each target of the expert's phases named ``prefix…``, in order, each IK solve warm-started from
    the last (the current configuration first) and, as the controller does, restarted from the
    episode's rest (look) posture when that fails. Phases whose targets read the robot's own state
    (a lift from where the grasp happened) are the caller's to leave out."""
    from scipy.spatial.transform import Rotation

    from tasks.robot import solve_ik

    u = env.unwrapped
    arm = u.agent.controller.controllers["arm"]
    kin = arm.kinematics
    limits = u.agent.robot.get_qlimits()[0].cpu().numpy()
    q_now = u.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
    q_rest = arm.q_rest if getattr(arm, "q_rest", None) is not None else q_now
    T_base_inv = np.linalg.inv(u.base_pose())
    q = q_now.copy()
    out = []
    for ph in (p for p in expert.phases if p.name.startswith(prefix)):
        T = T_base_inv @ ph.target(expert)
        q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, T, q, limits[:, 0], limits[:, 1], q_rest)
        if not ok:
            q_arm, _ = solve_ik(kin.pmodel, kin.end_link_idx, T, q_rest, limits[:, 0], limits[:, 1], q_rest, iters=100)
        q = np.concatenate([q_arm, q[7:]])
        kin.pmodel.compute_forward_kinematics(q)
        pose = kin.pmodel.get_link_pose(kin.end_link_idx)
        R = Rotation.from_quat(np.asarray(pose.q)[[1, 2, 3, 0]]).as_matrix()
        out.append((ph.name, float(np.linalg.norm(T[:3, 3] - np.asarray(pose.p))),
                    float(np.linalg.norm(Rotation.from_matrix(T[:3, :3] @ R.T).as_rotvec()))))
    return out
