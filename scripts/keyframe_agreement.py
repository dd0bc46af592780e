"""How well does the Appendix-B keyframe heuristic recover the scripted expert's own stage/reach labels?

    .venv/bin/python scripts/keyframe_agreement.py [--task T ...] [--n 20] [--seed 0] [--tol 3]
                                                   [--out results/keyframes_agreement.json]

For each task it runs the scripted expert (re-planning on) on ``--n`` ID episodes of base seed
``--seed``, exactly as demos are recorded, keeps only what a recorded demo holds (TCP pose, gripper
width), segments it with :func:`bench.keyframes.detect` and scores it against
:func:`bench.keyframes.expert_labels` (the expert's per-step phase labels) with
:func:`bench.keyframes.agreement` at ±``--tol`` control steps. One simulator process, one task at a time.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bench.keyframes as kf  # noqa: E402
from bench.keyframes import agreement, detect, expert_labels  # noqa: E402

THRESHOLDS = ("RATE_WINDOW", "V_STOP", "W_STOP", "V_DIP", "DIP_PROMINENCE", "GRIP_RATE", "GRIP_MIN", "LOOK_RADIUS",
              "LOOK_ANGLE", "AWAY_RADIUS", "MERGE_GAP", "ROT_LEVER")


def record(env, task: str, index: int, base_seed: int) -> dict:
    """One expert episode: per-step TCP pose (world 4×4), gripper width (m) and the expert's label.

    Row t is the state *before* action t (row 0 = the reset state); the label is the phase the
    expert is in when it chooses action t. The final state after the last action is appended with
    the last label repeated, so every array has ``steps + 1`` rows."""
    import tasks
    from bench.demos import run_expert
    from bench.seeding import episode_seed

    raw, info = env.reset(seed=episode_seed(task, "id", "id", index, base_seed), options={"episode_index": index})
    ex = tasks.get_task(task).make_expert(env, replan=True)
    u = env.unwrapped
    poses, widths, stages, kinds, phases = [], [], [], [], []

    def observe(lab):
        poses.append(np.asarray(u.tcp_pose(), dtype=np.float64))
        widths.append(float(u.agent.robot.get_qpos()[0, -2:].sum()))
        stages.append(int(lab["stage"]))
        kinds.append(str(lab["kind"]))
        phases.append(str(lab["phase"]))

    success, actions = run_expert(env, ex, u.max_steps, observe)  # the demos' loop and stopping rule
    steps = len(actions)
    observe({"stage": stages[-1], "kind": kinds[-1], "phase": phases[-1]})  # the final state, the last label
    return {"ee": np.stack(poses), "width": np.asarray(widths), "stage": np.asarray(stages),
            "kind": np.asarray(kinds), "phase": np.asarray(phases), "success": success, "steps": steps}


def main() -> int:
    import tasks
    from bench.episode import make_env

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", action="append", help="task name (repeatable; default: all six)")
    ap.add_argument("--n", type=int, default=20, help="episodes per task")
    ap.add_argument("--seed", type=int, default=0, help="base seed (thresholds were tuned on base seed 0)")
    ap.add_argument("--tol", type=int, default=3, help="match tolerance in control steps")
    ap.add_argument("--out", default=str(ROOT / "results" / "keyframes_agreement.json"))
    args = ap.parse_args()

    out: dict = {"n": args.n, "base_seed": args.seed, "tol": args.tol, "setting": "id@id",
                 "command": " ".join(["python", "scripts/keyframe_agreement.py", *sys.argv[1:]]),
                 "git_rev": _git_rev(),
                 "keyframes_md5": hashlib.md5((ROOT / "bench" / "keyframes.py").read_bytes()).hexdigest(),
                 "thresholds": {k: float(getattr(kf, k)) for k in THRESHOLDS}, "tasks": {}}
    for task in args.task or list(tasks.TASKS):
        env = make_env(task, "id")
        t0 = time.time()
        episodes, totals, offsets = [], {"labelled": 0, "detected": 0, "matched": 0}, []
        per_kind: dict[str, dict[str, int]] = {}
        for i in range(args.n):
            rec = record(env, task, i, args.seed)
            det = detect(rec["ee"], rec["width"])
            lab = expert_labels(rec["stage"], rec["kind"])
            score = agreement(det, lab, tol=args.tol)
            for k in totals:
                totals[k] += score[k]
            offsets += score["offsets"]
            for kind, c in score["by_kind"].items():
                acc = per_kind.setdefault(kind, {"labelled": 0, "detected": 0, "matched": 0})
                for k in acc:
                    acc[k] += c[k]
            episodes.append({"index": i, "steps": rec["steps"], "expert_success": rec["success"],
                             "n_stages_labelled": len(lab.stage_bounds) + 1, "n_stages_detected": len(det.stage_bounds) + 1,
                             "fraction": score["fraction"], "missed": score["missed"], "extra": score["extra"],
                             "labels": _seg(lab), "detected": _seg(det)})
        env.close()
        frac = totals["matched"] / max(totals["labelled"], 1)
        perfect = sum(e["fraction"] == 1.0 for e in episodes)
        out["tasks"][task] = {"fraction": frac, **totals, "by_kind": per_kind, "episodes_all_matched": perfect,
                              "mean_abs_offset": float(np.mean(np.abs(offsets))) if offsets else None,
                              "offset_histogram": {str(k): offsets.count(k) for k in sorted(set(offsets))},
                              "stage_count_correct": sum(e["n_stages_labelled"] == e["n_stages_detected"] for e in episodes),
                              "expert_successes": sum(e["expert_success"] for e in episodes),
                              "wall_s": round(time.time() - t0, 1), "per_episode": episodes}
        kinds = "  ".join(f"{k} {c['matched']}/{c['labelled']}" for k, c in per_kind.items())
        print(f"{task:14s} agreement ±{args.tol}: {frac:6.1%}  ({totals['matched']}/{totals['labelled']} labelled matched, "
              f"{totals['detected'] - totals['matched']} extra)  {kinds}  all-matched episodes {perfect}/{args.n}", flush=True)
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1))  # rewritten after each task: a crash keeps what was measured
    return 0


def _git_rev() -> str:
    """HEAD's short hash, with ``+dirty`` when the heuristic or this script differ from it."""
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    files = ["bench/keyframes.py", "scripts/keyframe_agreement.py"]
    st = subprocess.run(["git", "status", "--porcelain", "--", *files], cwd=ROOT, capture_output=True, text=True).stdout
    return rev + ("+dirty" if st.strip() else "")


def _seg(s) -> dict:
    return {"stage_bounds": list(map(int, s.stage_bounds)), "reach": [list(map(int, r)) for r in s.reach]}


if __name__ == "__main__":
    sys.exit(main())
