"""Episodes that reach the task's final-state success out of stage order (a diagnostic; writes nothing
under results/ unless ``--out`` says so).

    python scripts/stage_order.py --method act --task pnp_box --setting id --seed 1000 --trials 50 --part 0/2

``bench.episode.run_episode`` counts stages in order: stage k is credited only at a step where
stages < k are already credited, and an episode succeeds only when every stage is credited and the
task's final check holds. A policy that, say, drops pnp_box's object through the half-open flap
and pushes the flap past its open angle afterwards ends in the task's goal state (the last stage's
check holds) but is a timeout in the records. This script re-runs a cell's episodes exactly as the
evaluator does (same jobs, seeds and observation path; the method's cached checkpoint is used)
and prints one JSON line per episode: the in-order outcome, whether it matches the committed record,
and whether (and when first) the task's final check held in any order (``final_state_step``, which
records made since 2026-12-19 hold themselves; this script is for the ones made before).
``--part i/n`` runs every n-th episode from the i-th, so two processes can share the cell.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", required=True)
    ap.add_argument("--task", required=True)
    ap.add_argument("--setting", default="id")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--part", default="0/1", help="i/n: every n-th episode from the i-th")
    ap.add_argument("--results", default=str(ROOT / "results"), help="where the records to compare with are")
    args = ap.parse_args(argv)

    from bench import evaluator
    from bench.contract import get_profile
    from bench.registry import load_method

    try:
        part, nparts = (int(x) for x in args.part.split("/"))
        method, profile = load_method(args.method), get_profile(args.profile)
    except (ValueError, KeyError) as e:
        print(f"stage_order: {e}", file=sys.stderr)
        return 2
    cells = evaluator.plan_cells([method], args.task, args.setting, args.trials, args.seed, profile, set())
    path = evaluator.run_dir_for(Path(args.results), args.task, args.setting, args.seed, profile) / "episodes.jsonl"
    recorded = {}
    if path.exists():
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r["method"] == method.name and r["method_hash"] == cells[0].method_hash:
                recorded[r["trial"]] = r
    for cell in cells:
        for job in cell.jobs[part::nparts]:
            _, r = evaluator.run_job(job)
            rec = recorded.get(job.index)
            print(json.dumps({
                "trial": job.index, "stream": job.stream, "success": r["success"], "stage_steps": r["stage_steps"],
                "matches_record": None if rec is None else rec["stage_steps"] == r["stage_steps"],
                "final_state_success": r["final_state_success"], "final_state_step": r["final_state_step"]}),
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
