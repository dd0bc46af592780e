"""Which recorded episodes does the current code still place where they were recorded?

    .venv/bin/python scripts/placement_diff.py --task pnp_box [--results results]

After a change to a task's regions or placement rules, re-draws every episode of the task's
records under ``<results>/runs/`` (same episode seed and index as ``bench run``) and counts, per
setting@stream, the episodes whose object placements are unchanged (to the records' 4 decimals).
Session 21: the box tasks' reach rule (tasks.box.FlapReach) left every ``id``-stream placement as
it was and re-drew the refused ``ood``/``workspace`` ones.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    from bench.cli import _quiet_maniskill

    _quiet_maniskill()
    from bench.episode import make_env
    from bench.seeding import episode_seed

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", required=True)
    ap.add_argument("--results", default=str(ROOT / "results"))
    args = ap.parse_args()
    recorded: dict[tuple, dict] = {}
    for f in sorted(Path(args.results).glob("runs/*/episodes.jsonl")):
        for line in f.open():
            r = json.loads(line)
            if r["task"] == args.task:
                recorded[(r["setting"], r["stream"], r["base_seed"], r["trial"])] = r["placement"]
    if not recorded:
        print(f"error: no records of {args.task} under {args.results}/runs", file=sys.stderr)
        return 2
    envs, counts = {}, {}
    for (setting, stream, base, i), placed in sorted(recorded.items()):
        if (setting, stream) not in envs:
            envs[(setting, stream)] = make_env(args.task, setting, stream)
        env = envs[(setting, stream)]
        env.reset(seed=episode_seed(args.task, setting, stream, i, base), options={"episode_index": i})
        now = env.unwrapped.placement.objects
        same = all(np.allclose(np.round(now[k], 4), v, atol=1.5e-4) for k, v in placed.items())
        c = counts.setdefault(f"{setting}@{stream}", [0, 0])
        c[0], c[1] = c[0] + same, c[1] + 1
    for cell, (same, n) in sorted(counts.items()):
        print(f"{args.task} {cell}: {same}/{n} recorded placements unchanged")
    for env in envs.values():
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
