"""Measure the expert on every (task, setting, stream) cell and write results/expert/.

    .venv/bin/python scripts/expert_table.py [--task T ...] [--trials 20] [--seed 0] [--method expert]

Each cell is one `bench run --json` summary saved as results/expert/<method>/<task>_<setting>@<stream>.json
with the git revision that produced it; a cell already measured at the current revision is skipped
(rerun after a crash resumes). results/expert/<method>/table.md is regenerated from the saved cells.
Refuses to run on a work tree whose tasks/ or bench/ differ from the commit, so every number names
the code that produced it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CELLS = [("id", "id"), ("ood", "ood"), ("dynamic", "id"), ("dynamic", "workspace"), ("clutter", "id"), ("clutter", "workspace")]


def git_rev() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()


def dirty() -> bool:
    out = subprocess.run(["git", "status", "--porcelain", "--", "tasks", "bench"], cwd=ROOT, capture_output=True, text=True)
    return any(line[:2] != "??" for line in out.stdout.splitlines())


def main() -> int:
    import tasks
    from bench.atomic import write_json_atomic

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", action="append")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", default="expert")
    ap.add_argument("--cells", default=",".join(f"{s}@{st}" for s, st in CELLS))
    args = ap.parse_args()
    if dirty():
        print("error: tasks/ or bench/ have uncommitted changes; commit first so results name their code", file=sys.stderr)
        return 2
    rev = git_rev()
    out_dir = ROOT / "results" / "expert" / args.method
    out_dir.mkdir(parents=True, exist_ok=True)
    cells = [tuple(c.split("@")) for c in args.cells.split(",")]
    # The per-episode records stay out of results/runs: the expert is a reference row, not a table cell.
    records = Path(tempfile.mkdtemp(prefix="expert_table_"))
    for task in args.task or list(tasks.TASKS):
        for setting, stream in cells:
            path = out_dir / f"{task}_{setting}@{stream}.json"
            if path.exists():
                old = json.loads(path.read_text())
                if old.get("git_rev") == rev and old.get("trials") == args.trials and old.get("base_seed") == args.seed:
                    continue
            cmd = [str(ROOT / ".venv/bin/bench"), "run", "--task", task, "--setting", setting, "--stream", stream,
                   "--method", args.method, "--trials", str(args.trials), "--seed", str(args.seed), "--json",
                   "--results", str(records)]
            r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if r.returncode != 0:
                print(f"{task} {setting}@{stream}: failed: {r.stderr.strip().splitlines()[-1:]}", flush=True)
                continue
            summary = json.loads(r.stdout.strip().splitlines()[-1])
            summary["git_rev"] = rev
            summary["command"] = " ".join(["bench", *cmd[1:-2]])
            write_json_atomic(path, summary)
            print(f"{task} {setting}@{stream}: {summary['successes']}/{summary['trials']} "
                  f"median steps {summary['median_steps']} failures {summary['failures']}", flush=True)
    write_table(out_dir)
    return 0


def write_table(out_dir: Path) -> None:
    rows = []
    for p in sorted(out_dir.glob("*.json")):
        d = json.loads(p.read_text())
        rows.append(d)
    lines = [f"# `{out_dir.name}` on every cell", "",
             "| task | setting@stream | success | per-stage | Avg Len | median steps | IK failures | disturbance fired | failures | rev |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for d in rows:
        stages = " ".join(f"{x:.0%}" for x in d["stage_success"])
        fired = "" if d["disturbance_fired"] is None else f"{d['disturbance_fired']:.0%}"
        lines.append(f"| {d['task']} | {d['setting']}@{d['stream']} | {d['successes']}/{d['trials']} | {stages} | "
                     f"{d['average_length']:.2f} | {d['median_steps']} | {d['ik_failures']} | {fired} | "
                     f"{d['failures'] or '-'} | {d['git_rev']} |")
    lines += ["", "Each row: `" + (rows[0]["command"].split(" --task")[0] if rows else "bench run") +
              " --task T --setting S --stream X --trials N --seed 0 --json`, at the revision shown."]
    (out_dir / "table.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
