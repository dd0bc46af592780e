"""Pair two method configs on the same episodes of one cell, whatever `bench tables` counts as current:

    .venv/bin/python scripts/pair_configs.py --task T --setting S [--stream ST] [--seed 1000] \
        [--profile paper] [--results results | --file RECORDS.jsonl] METHOD[:HASH][@ENV] METHOD[:HASH][@ENV]

e.g. sid-closed's records before and after a config change (`sid-closed:e0bc13 sid-closed:d0665f`), or
sid-closed against sid-open. Prints each side's successes with a Wilson 95 % interval, the paired
won / lost with McNemar's exact p (bench.tables.paired: same trial and seed, same env config), and how
many paired episodes ran step for step alike (same success and length). Without a hash prefix a side
is the method's records of the current code's method hash; without `@ENV` (an env-hash prefix) the
records of the current code's scene config. Two sides on different scene configs (a retrained
baseline against its earlier-scene records, `dp3 dp3@31a599`) start from the same seeds but not the
same scene: they get no McNemar test, only the count of trials that ran alike step for step.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.paper import paper_stream  # noqa: E402
from bench.stats import mcnemar_exact, wilson  # noqa: E402
from bench.tables import Cell, current_env_hash, current_method_hash, paired  # noqa: E402


def side(records: list[dict], spec: str, task: str, setting: str, stream: str) -> Cell:
    spec, _, env = spec.partition("@")
    method, _, prefix = spec.partition(":")
    prefix = prefix or (current_method_hash(method) or "")
    env = env or current_env_hash(task, setting, stream) or ""
    mine = [r for r in records if r["method"] == method and r["stream"] == stream
            and r["method_hash"].startswith(prefix) and r["env_hash"].startswith(env)]
    if not mine:
        raise SystemExit(f"error: no records of {spec} in {task} {setting}@{stream} (env {env or 'any'})")
    for key in ("method_hash", "env_hash"):
        hashes = {r[key] for r in mine}
        if len(hashes) > 1:
            raise SystemExit(f"error: {spec}@{env} matches {key.replace('_', ' ')}es {sorted(hashes)}: give a longer prefix")
    return Cell(method, task, setting, stream, mine)


def cell_arguments(ap: argparse.ArgumentParser) -> None:
    """The arguments that name one cell's records (shared with scripts/failures_by_region.py)."""
    ap.add_argument("--task", required=True)
    ap.add_argument("--setting", required=True)
    ap.add_argument("--stream", default=None, help="default: the paper rule's stream for the first method (bench.paper.paper_stream)")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--results", type=Path, default=ROOT / "results")
    ap.add_argument("--file", type=Path, default=None, help="an episodes.jsonl elsewhere (an experiment's copy)")


def cell_records(args: argparse.Namespace, method_spec: str) -> tuple[list[dict], str]:
    """(every record of the cell's file, the stream): ``--stream`` or the paper rule's for ``method_spec``."""
    stream = args.stream or paper_stream(method_spec.partition(":")[0], args.setting)
    path = args.file or args.results / "runs" / f"{args.task}_{args.setting}_seed{args.seed}_{args.profile}" / "episodes.jsonl"
    if not path.exists():
        raise SystemExit(f"error: no records at {path}")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()], stream


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cell_arguments(ap)
    ap.add_argument("a")
    ap.add_argument("b")
    args = ap.parse_args(argv)
    records, stream = cell_records(args, args.a)
    a, b = (side(records, s, args.task, args.setting, stream) for s in (args.a, args.b))
    for spec, c in ((args.a, a), (args.b, b)):
        lo, hi = wilson(c.k, c.n)
        print(f"{spec} ({c.group[0]}): {c.k}/{c.n} = {100 * c.rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]")
    ra = {(r["trial"], r["seed"]): (r["success"], r["steps"]) for r in a.records}
    rb = {(r["trial"], r["seed"]): (r["success"], r["steps"]) for r in b.records}
    both = ra.keys() & rb.keys()
    alike = sum(ra[k] == rb[k] for k in both)
    if a.group[1] != b.group[1]:
        print(f"scene configs differ (env {a.group[1]} / {b.group[1]}): the same seeds, not the same episodes, "
              f"so no McNemar; {alike} of {len(both)} trials alike step for step")
        return
    won, lost, n = paired(a, b)
    print(f"paired {n}: {args.a} won {won}, lost {lost}, McNemar p = {mcnemar_exact(won, lost):.2g}; "
          f"{alike} alike step for step")


if __name__ == "__main__":
    main()
