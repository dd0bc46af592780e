"""Which look poses show a stage's target while the robot holds the previous stage's object.

    python experiments/held_view_probe/held_view_probe.py --task pour_water --stage 1 --n 20

For OOD resets at Ω's seeds (``sid.training.OMEGA_SEED_BASE`` + i: the range SID's training already
samples, never an evaluation seed) the scripted expert runs until stage ``--stage`` begins (back at
the look pose, holding what it grasped), then the state is saved and, for each candidate look pose
(the look pose shifted or turned in the TCP frame), the robot moves there for ``--settle`` steps and
the wrist camera counts the stage target's pixels. For pour_water it also counts the water spheres
the move spilled from the teapot. One line per reset: ``name:pixels`` per candidate, ``(ikNmm)``
where the controller did not reach the pose, ``[sN]`` where N spheres spilled. Feeds
``SIDConfig.recovery_turns`` / ``recovery_shifts``; the choice is measured in closed loop afterwards.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def candidates(shifts: list[float], turns_deg: list[float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The look pose itself, ± shifts along the TCP's x and y and up (−z), ± turns about x and y."""
    out = {"look": (np.zeros(3), np.zeros(3))}
    for d in shifts:
        for axis, name in ((0, "x"), (1, "y")):
            for sign in (1, -1):
                v = np.zeros(3)
                v[axis] = sign * d
                out[f"t{name}{'+' if sign > 0 else '-'}{round(d * 100)}cm"] = (v, np.zeros(3))
        out[f"up{round(d * 100)}cm"] = (np.array([0.0, 0.0, -d]), np.zeros(3))
    for a in turns_deg:
        for axis, name in ((0, "x"), (1, "y")):
            for sign in (1, -1):
                r = np.zeros(3)
                r[axis] = sign * np.deg2rad(a)
                out[f"r{name}{'+' if sign > 0 else '-'}{a:g}"] = (np.zeros(3), r)
    return out


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    import gymnasium as gym

    import tasks
    from bench.observations import wrist_cloud
    from sid.training import OMEGA_SEED_BASE
    from tasks.geometry import ee_pose_action, so3_exp
    from tasks.perception import WRIST, capture

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", required=True)
    ap.add_argument("--stage", type=int, default=1, help="the stage whose start view is probed")
    ap.add_argument("--n", type=int, default=20, help="OOD resets (Ω's seeds)")
    ap.add_argument("--shift", type=float, action="append", help="m (repeatable; default 0.08 and 0.15)")
    ap.add_argument("--turn", type=float, action="append", help="degrees (repeatable; default 15 and 30)")
    ap.add_argument("--settle", type=int, default=25, help="control steps to reach each candidate pose")
    args = ap.parse_args()
    info = tasks.get_task(args.task)
    if not 0 < args.stage < len(info.env_cls.stages):
        print(f"error: --stage must be 1..{len(info.env_cls.stages) - 1} for {args.task}", file=sys.stderr)
        return 2
    target = info.env_cls.stages[args.stage].object_key
    cands = candidates(args.shift or [0.08, 0.15], args.turn or [15.0, 30.0])
    env = gym.make(info.env_id, placement="ood")
    u = env.unwrapped
    spill = getattr(u, "water_in_teapot", None)
    try:
        for i in range(args.n):
            env.reset(seed=OMEGA_SEED_BASE + i)
            ex = info.make_expert(env, replan=True)
            grip = 1.0
            for _ in range(u.max_steps):
                lab = ex.label()
                if lab["stage"] == args.stage and lab["kind"] == "approach":
                    break
                a = ex.act()
                grip = float(a[-1])  # hold the gripper as the expert last commanded it
                env.step(a)
            state, T_ee, base = u.get_state_dict(), u.tcp_pose(), u.base_pose()
            row = []
            for name, (dt, dr) in cands.items():
                u.set_state_dict(state)
                T = T_ee.copy()
                T[:3, :3] = T_ee[:3, :3] @ so3_exp(dr)
                T[:3, 3] = T_ee[:3, 3] + T_ee[:3, :3] @ dt
                action = ee_pose_action(np.linalg.inv(base) @ T, grip)
                for _ in range(args.settle):
                    env.step(action)
                wc = wrist_cloud(env, capture(env, WRIST, rgb=True))
                px = int((wc["label"] == wc["labels"].index(target)).sum())
                err = np.linalg.norm(u.tcp_pose()[:3, 3] - T[:3, 3])
                cell = f"{name}:{px}" + ("" if err < 0.01 else f"(ik{err * 1000:.0f}mm)")
                if spill is not None:
                    inside = spill()
                    lost = int(len(inside) - inside.sum())
                    cell += f"[s{lost}]" if lost else ""
                row.append(cell)
            print(f"reset {i} (seed {OMEGA_SEED_BASE + i}) | " + " ".join(row), flush=True)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
