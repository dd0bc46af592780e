"""How much of a one-step change of the commanded EE target the arm realises (README.md here).

    python experiments/hang_cup_grasp/achieved.py --t0 10 --axis x [--task hang_cup] [--index 0]

Replays demo ``--index`` of the task's 2-demo set (SID's) as ``bench.demos.execute_relative`` does
(each target = the measured TCP pose · the recorded relative action) twice: plainly, and with the
target of step ``--t0`` alone moved by 1 cm along a TCP axis (x, y, z) or 5° about one (rx, ry, rz).
Prints the second path in the TCP frame of the first, step by step: what is left of the change.
"""
from __future__ import annotations

import argparse

import h5py
import numpy as np

from bench.demos import DemoRequest, demo_env, find_demo_set
from bench.evaluator import DEMO_SEED
from tasks.geometry import ee_pose_action, inv, so3_exp, so3_log


def replay(demo, index: int, t0: int, change: np.ndarray | None, steps: int) -> list[np.ndarray]:
    with demo_env(demo, index) as (env, name, states):
        u = env.unwrapped
        u.set_state_dict(states[0])
        with h5py.File(demo.h5, "r") as f:
            rel = f[name]["sid_bench/rel_action"][:].astype(np.float64)
            grip = f[name]["sid_bench/gripper_cmd"][:]
        path = []
        for t in range(t0 + steps):
            ee = inv(u.base_pose()) @ u.tcp_pose()
            path.append(ee)
            target = ee @ rel[t]
            if change is not None and t == t0:
                target = target @ change
            env.step(ee_pose_action(target, float(grip[t])))
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="hang_cup")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--t0", type=int, default=10)
    ap.add_argument("--axis", choices=("x", "y", "z", "rx", "ry", "rz"), default="x")
    ap.add_argument("--steps", type=int, default=12)
    args = ap.parse_args()
    demo = find_demo_set(args.task, DemoRequest(2, "id"), DEMO_SEED)
    if demo is None:
        raise SystemExit(f"error: no 2-demo ID set of {args.task} in the cache: `bench demos --task {args.task} --n 2` first")
    change = np.eye(4)
    if args.axis in ("x", "y", "z"):
        change["xyz".index(args.axis), 3] = 0.01
    else:
        change[:3, :3] = so3_exp(np.deg2rad(5.0) * np.eye(3)["xyz".index(args.axis[1])])
    plain = replay(demo, args.index, args.t0, None, args.steps)
    moved = replay(demo, args.index, args.t0, change, args.steps)
    print(f"{args.task} demo {args.index} of {demo.id}: target of step {args.t0} moved by 1 cm / 5° along / about TCP {args.axis}")
    for t in range(args.t0, args.t0 + args.steps):
        E = inv(plain[t]) @ moved[t]
        print(f"  step {t - args.t0:2d} after: {np.round(1000 * E[:3, 3], 2).tolist()} mm, "
              f"{np.round(np.rad2deg(so3_log(E[:3, :3])), 2).tolist()} deg (TCP frame)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
