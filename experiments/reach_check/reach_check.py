"""How far out of the arm's reach is each episode's expert path? A kinematic check, no physics.

    .venv/bin/python experiments/reach_check/reach_check.py --task pnp_box --setting ood [--stream ood] [--trials 50]
                                                            [--seed 1000] [--phases flap_] [--records results/runs/...]

For each episode of (task, setting, stream, base seed) — the same episode seeds ``bench run``
uses — resets the scene, builds the task's expert and walks the targets of its phases whose names
start with ``--phases`` (default ``flap_``: the box tasks' push) through the controller's own IK
(``bench.reach.path_miss``). Prints, per
episode, the placement, the worst position / rotation miss of the nearest reachable configuration
and the first phase that is out of reach; with ``--records`` also each method's outcome of that
stage in those records. Why: in pnp_box ``ood``/``dynamic``/``clutter`` SID's stage-0 failures
gather at boxes far from the base, where the controller logs IK failures (README.md here).
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    import tasks
    from bench.episode import make_env
    from bench.reach import path_miss
    from bench.seeding import episode_seed
    from tasks.robot import IK_POS_TOL, IK_ROT_TOL

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="pnp_box")
    ap.add_argument("--setting", default="ood")
    ap.add_argument("--stream", default=None, help="episode stream (default: the setting's own, workspace for dynamic/clutter)")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1000, help="base seed")
    ap.add_argument("--phases", default="flap_", help="prefix of the expert phase names to check")
    ap.add_argument("--records", default=None, help="an episodes.jsonl to join (stage 0 outcome per method)")
    args = ap.parse_args()
    stream = args.stream or {"id": "id", "ood": "ood"}.get(args.setting, "workspace")
    info = tasks.get_task(args.task)
    env = make_env(args.task, args.setting, stream)
    u = env.unwrapped
    recs: dict[int, dict[str, bool]] = {}
    if args.records:
        for line in open(args.records):
            r = json.loads(line)
            if r["stream"] == stream and r["base_seed"] == args.seed:
                recs.setdefault(r["trial"], {})[r["method"]] = bool(r["stage_success"][0])
    methods = sorted({m for v in recs.values() for m in v})
    print(f"{args.task} {args.setting}@{stream} base seed {args.seed}: expert phases '{args.phases}*' "
          f"(IK tolerance {IK_POS_TOL * 1000:.0f} mm / {np.rad2deg(IK_ROT_TOL):.0f} deg)")
    print("trial  box x     y    yaw | worst mm  deg  first out of reach | " + " ".join(methods))
    n_out = 0
    for i in range(args.trials):
        seed = episode_seed(args.task, args.setting, stream, i, args.seed)
        env.reset(seed=seed, options={"episode_index": i})
        ex = info.make_expert(env)
        miss = path_miss(env, ex, args.phases)
        worst_p = max(m[1] for m in miss)
        worst_r = max(m[2] for m in miss)
        first = next((m[0] for m in miss if m[1] >= IK_POS_TOL or m[2] >= IK_ROT_TOL), "-")
        n_out += first != "-"
        key = info.env_cls.stages[0].object_key
        bx, by, byaw = u.placement.objects[key]
        outcome = " ".join(("ok" if recs[i][m] else "FAIL") if m in recs.get(i, {}) else "?" for m in methods)
        print(f"{i:5d} {bx:+.3f} {by:+.3f} {np.rad2deg(byaw):+4.0f} | {worst_p * 1000:7.1f} {np.rad2deg(worst_r):4.1f}  "
              f"{first:18s} | {outcome}")
    print(f"{n_out}/{args.trials} episodes have an expert target out of reach")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
