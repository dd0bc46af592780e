"""Measure the demo pipeline per task and write results/demos/<task>.json and results/demos/report.md.

    .venv/bin/python scripts/demo_report.py [--task T ...] [--n 100] [--relative 20]

Per task: records the N-demo set from the ID region (timed: the ≤ 15 min goal is for N = 100) and
derives the 2- and 10-demo sets from it (their first demos; identical to recording them), replays
the 2-demo set with ManiSkill's own tool, executes the recorded relative EE actions of the first
``--relative`` demos through the controller, and reports the set's size. Resumable: a task whose
JSON names the current revision is skipped. Refuses a dirty tasks/ or bench/ (numbers name code).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()


def main() -> int:
    from bench.cli import _quiet_maniskill

    _quiet_maniskill()
    import tasks
    from bench.atomic import write_json_atomic
    from bench.demos import SETTLE_STEPS, check_demo_file, execute_relative, record_demo_set

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", action="append")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--relative", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1, help="recording processes (the same set as 1)")
    ap.add_argument("--rest-steps", type=int, default=40,
                    help="steps holding the last target for demos not settled within SETTLE_STEPS (40 = 2 s)")
    args = ap.parse_args()
    if any(line[:2] != "??" for line in git("status", "--porcelain", "--", "tasks", "bench").splitlines()):
        print("error: tasks/ or bench/ have uncommitted changes; commit first so results name their code", file=sys.stderr)
        return 2
    rev = git("rev-parse", "--short", "HEAD")
    out_dir = ROOT / "results" / "demos"
    out_dir.mkdir(parents=True, exist_ok=True)
    for task in args.task or list(tasks.TASKS):
        path = out_dir / f"{task}.json"
        if path.exists() and json.loads(path.read_text()).get("git_rev") == rev:
            continue
        t0 = time.time()
        big = record_demo_set(task, args.n, "id", seed=0, workers=args.workers)
        record_s = big.meta["wall_s"] if "derived_from" not in big.meta else None
        sets = {n: record_demo_set(task, n, "id", seed=0) for n in (2, 10) if n < args.n}
        check_demo_file(big.h5)
        r = subprocess.run([sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(sets[2].h5),
                            "--use-first-env-state"], capture_output=True, text=True, cwd=sets[2].path)
        m = re.search(r"Replayed (\d+) episodes, (\d+)/(\d+)", r.stdout + r.stderr)
        rel = [execute_relative(big, i) for i in range(min(args.relative, args.n))]
        # the ones not settled within SETTLE_STEPS: do they come to rest later (a settling quantity,
        # e.g. the hung mug's PhysX resting jitter), or never (the path itself is off)?
        late = [x["index"] for x in rel if not x["success_settled"]]
        at_rest = sum(x["success_settled"] for x in rel) + sum(
            execute_relative(big, i, settle=args.rest_steps)["success_settled"] for i in late)
        res = {
            "task": task, "git_rev": rev, "n": args.n, "demo_set": big.id, "record_s": record_s,
            "workers": args.workers,
            "record_s_per_demo": None if record_s is None else round(record_s / args.n, 2), "attempts": big.meta["attempts"],
            "failed_and_retried": len(big.meta["failed_seeds"]), "size_mb": big.meta["size_mb"],
            "sets": {str(n): s.id for n, s in sets.items()},
            "maniskill_replay_2": {"ok": int(m.group(2)) if m else None, "of": int(m.group(3)) if m else None,
                                   "returncode": r.returncode},
            "relative_ee": {"success": sum(x["success"] for x in rel), "of": len(rel),
                            "success_settled": sum(x["success_settled"] for x in rel), "settle_steps": SETTLE_STEPS,
                            "not_settled": late, "success_at_rest": at_rest, "rest_steps": args.rest_steps,
                            "max_pos_err_mm": round(1000 * max(x["max_pos_err_m"] for x in rel), 3),
                            "max_rot_err_deg": round(max(x["max_rot_err_deg"] for x in rel), 3)},
            "wall_s": round(time.time() - t0, 1),
            "command": f"python scripts/demo_report.py --task {task} --n {args.n} --relative {args.relative} --workers {args.workers} "
                       f"--rest-steps {args.rest_steps}",
        }
        write_json_atomic(path, res)
        print(json.dumps(res), flush=True)
    write_report(out_dir)
    return 0


def write_report(out_dir: Path) -> None:
    import tasks

    # one <task>.json per task; other JSON files there (keyframes, pour_water_margin) are not rows
    rows = [json.loads((out_dir / f"{t}.json").read_text()) for t in sorted(tasks.TASKS) if (out_dir / f"{t}.json").exists()]
    lines = ["# Demo pipeline per task", "",
             "| task | N | workers | record time | s/demo | attempts (failed) | size MB | ManiSkill replay of the 2-set | "
             "relative-EE execution (+ settle) | "
             "max EE error | rev |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in rows:
        rp, re_ = d["maniskill_replay_2"], d["relative_ee"]
        rec = "-" if d["record_s"] is None else f"{d['record_s'] / 60:.1f} min"
        settled = f" ({re_['success_settled']})" if "success_settled" in re_ else ""
        if "success_at_rest" in re_:
            settled = f" ({re_['success_settled']}; {re_['success_at_rest']} within {re_['rest_steps']})"
        lines.append(f"| {d['task']} | {d['n']} | {d.get('workers', 1)} | {rec} | {d['record_s_per_demo']} | "
                     f"{d['attempts']} ({d['failed_and_retried']}) | "
                     f"{d['size_mb']} | {rp['ok']}/{rp['of']} | {re_['success']}/{re_['of']}{settled} | "
                     f"{re_['max_pos_err_mm']} mm / {re_['max_rot_err_deg']}° | {d['git_rev']} |")
    lines += ["", "Each row: the `command` in results/demos/<task>.json, at the revision shown (2 CPU cores). "
              "Relative-EE execution: successes within the demo's length (in brackets: also within "
              "`bench.demos.SETTLE_STEPS` more steps holding the last target, where measured; after the semicolon: "
              "also within `--rest-steps` steps)."]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
