"""Is a path within the arm's reach? A kinematic check with the controller's own IK.

Used by ``experiments/reach_check/`` (the expert's path per episode), ``experiments/demo_reach/`` (the
demos' object-relative path replayed at an episode's placement) and the placement-rule tests: a
region is "reachable" (docs/design.md §6) when the expert's planned targets are, not only when the
expert eventually succeeds by pressing against its reach limit.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def targets_miss(env, targets: Iterable[tuple[str, np.ndarray]], q_start: np.ndarray | None = None) -> list[tuple[str, float, float]]:
    """(name, position miss m, rotation miss rad) of the nearest reachable configuration for each
    named TCP target (4×4, robot base frame), in order, each IK solve warm-started from the last
    (``q_start`` first, default the current configuration) and, as the controller does, restarted
    from the episode's rest (look) posture when that fails."""
    from scipy.spatial.transform import Rotation

    from tasks.robot import solve_ik

    u = env.unwrapped
    arm = u.agent.controller.controllers["arm"]
    kin = arm.kinematics
    limits = u.agent.robot.get_qlimits()[0].cpu().numpy()
    q_now = u.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
    q_rest = arm.q_rest if getattr(arm, "q_rest", None) is not None else q_now
    q = (q_now if q_start is None else np.asarray(q_start, dtype=np.float64)).copy()
    out = []
    for name, T in targets:
        q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, T, q, limits[:, 0], limits[:, 1], q_rest)
        if not ok:
            q_arm, _ = solve_ik(kin.pmodel, kin.end_link_idx, T, q_rest, limits[:, 0], limits[:, 1], q_rest, iters=100)
        q = np.concatenate([q_arm, q[7:]])
        kin.pmodel.compute_forward_kinematics(q)
        pose = kin.pmodel.get_link_pose(kin.end_link_idx)
        R = Rotation.from_quat(np.asarray(pose.q)[[1, 2, 3, 0]]).as_matrix()
        out.append((name, float(np.linalg.norm(T[:3, 3] - np.asarray(pose.p))),
                    float(np.linalg.norm(Rotation.from_matrix(T[:3, :3] @ R.T).as_rotvec()))))
    return out


def path_miss(env, expert, prefix: str) -> list[tuple[str, float, float]]:
    """:func:`targets_miss` of the targets of the expert's phases named ``prefix…``, from the current
    configuration. Phases whose targets read the robot's own state (a lift from where the grasp
    happened) are the caller's to leave out."""
    T_base_inv = np.linalg.inv(env.unwrapped.base_pose())
    return targets_miss(env, ((ph.name, T_base_inv @ ph.target(expert)) for ph in expert.phases if ph.name.startswith(prefix)))
