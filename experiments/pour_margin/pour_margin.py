"""pour_water: how far above the 0.6 success threshold the expert's pours end, and whether the
demos that fail relative-EE execution are the ones with a thin margin.

    .venv/bin/python experiments/pour_margin/pour_margin.py [--n 20] [--out experiments/pour_margin/pour_water_margin.json]

Per demo of the ID-region set (seed 0): the fraction of water spheres in the cup at the demo's
last recorded state and its maximum over the demo (read from the stored env states, no stepping),
and the outcome of executing its relative EE actions through the controller
(``bench.demos.execute_relative``, the check of issue 3). Refuses a dirty tasks/ or bench/.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def fractions(demo, index: int) -> list[float]:
    """Water fraction in the cup at every recorded state of demo ``index``."""
    from bench.demos import demo_env

    out = []
    with demo_env(demo, index) as (env, _, states):
        for s in states:
            env.unwrapped.set_state_dict(s)
            out.append(float(env.unwrapped.water_in_cup().mean()))
    return out


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    from bench.atomic import write_json_atomic
    from bench.demos import SETTLE_STEPS, execute_relative, record_demo_set
    from bench.evaluator import demo_workers
    from bench.reports import code_is_dirty, git_short_rev
    from tasks.envs.pour_water import WaterSpec

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--out", default=str(HERE / "pour_water_margin.json"))
    args = ap.parse_args()
    if code_is_dirty():
        print("error: tasks/ or bench/ have uncommitted changes; commit first so results name their code", file=sys.stderr)
        return 2
    t0 = time.time()
    demo = record_demo_set("pour_water", args.n, "id", seed=0, workers=demo_workers())
    threshold = WaterSpec().pour_fraction
    rows = []
    for i in range(args.n):
        fr = fractions(demo, i)
        rel = execute_relative(demo, i)
        rows.append({"index": i, "final": round(fr[-1], 3), "max": round(max(fr), 3),
                     "relative_success": bool(rel["success"]),
                     "relative_success_settled": bool(rel["success_settled"]), "max_pos_err_mm": round(1000 * rel["max_pos_err_m"], 3)})
        print(rows[-1], flush=True)
    final = np.array([r["final"] for r in rows])
    ok = np.array([r["relative_success"] for r in rows])
    res = {"task": "pour_water", "git_rev": git_short_rev(), "demo_set": demo.id, "n": args.n,
           "threshold": threshold, "final_fraction": {"min": float(final.min()), "median": float(np.median(final)),
                                                       "max": float(final.max())},
           "relative_success": int(ok.sum()), "relative_success_settled": sum(r["relative_success_settled"] for r in rows),
           "settle_steps": SETTLE_STEPS,
           "final_fraction_of_relative_failures": sorted(float(f) for f in final[~ok]),
           "demos": rows, "wall_s": round(time.time() - t0, 1),
           "command": f"python experiments/pour_margin/pour_margin.py --n {args.n}"}
    write_json_atomic(Path(args.out), res)
    print({k: v for k, v in res.items() if k != "demos"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
