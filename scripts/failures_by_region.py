"""Where in the placement region does a method fail? One method config's episodes of one cell, split by
each placed object's coordinates:

    .venv/bin/python scripts/failures_by_region.py --task T --setting S [--stream ST] [--seed 1000] \
        [--profile paper] [--results results | --file RECORDS.jsonl] [--bins 4] [--list] METHOD[:HASH_PREFIX]

For every object key in the records' ``placement`` (x, y, yaw as the task's placement protocol drew
them) and each coordinate, the episodes are cut into ``--bins`` equal-count bins along it, and each bin
prints its range, successes / episodes, and how many of its failures are timeouts and how many had
IK failures (the arm could not reach a commanded target). ``--list`` also prints every episode sorted
by the first object's y. Records are chosen as in scripts/pair_configs.py (without a hash prefix: the
current code's method hash). A reading aid for the closing notes: which part of a region, not which
policy decision, a failure belongs to; it tests nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COORDS = ("x", "y", "yaw")


def bins_along(records: list[dict], key: str, coord: int, n_bins: int) -> list[dict]:
    """Equal-count bins of ``records`` along placement[key][coord]: range, n, successes, timeouts, with IK failures."""
    recs = sorted(records, key=lambda r: r["placement"][key][coord])
    out = []
    for part in np.array_split(np.arange(len(recs)), min(n_bins, len(recs))):
        rs = [recs[i] for i in part]
        fails = [r for r in rs if not r["success"]]
        out.append({"lo": rs[0]["placement"][key][coord], "hi": rs[-1]["placement"][key][coord], "n": len(rs),
                    "success": sum(r["success"] for r in rs),
                    "timeouts": sum(r.get("failure_reason") == "timeout" for r in fails),
                    "ik": sum(r.get("ik_failures", 0) > 0 for r in fails)})
    return out


def main(argv: list[str] | None = None) -> None:
    from scripts import pair_configs  # the cell's record selection, shared

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    pair_configs.cell_arguments(ap)
    ap.add_argument("--bins", type=int, default=4)
    ap.add_argument("--list", action="store_true", help="also every episode, sorted by the first object's y")
    ap.add_argument("method")
    args = ap.parse_args(argv)
    if args.bins < 1:
        raise SystemExit(f"error: --bins {args.bins}: expected ≥ 1")
    records, stream = pair_configs.cell_records(args, args.method)
    cell = pair_configs.side(records, args.method, args.task, args.setting, stream)
    recs = [r for r in cell.records if r.get("placement")]
    if not recs:
        raise SystemExit(f"error: {args.method}'s records in {args.task} {args.setting} carry no placements")
    print(f"{args.method} ({cell.group[0]}) {args.task} {args.setting}@{stream}: {cell.k}/{cell.n} succeeded")
    keys = list(recs[0]["placement"])
    for key in keys:
        for c, name in enumerate(COORDS):
            row = "  ".join(f"[{b['lo']:+.3f}, {b['hi']:+.3f}] {b['success']}/{b['n']} (fail: {b['timeouts']} timeout, "
                            f"{b['ik']} IK)" for b in bins_along(recs, key, c, args.bins))
            print(f"{key:>8s} {name:3s}  {row}")
    if args.list:
        for r in sorted(recs, key=lambda r: r["placement"][keys[0]][1]):
            where = "  ".join(f"{k} " + " ".join(f"{v:+.3f}" for v in r["placement"][k]) for k in keys)
            ps = r.get("policy_stats") or {}
            print(f"trial {r['trial']:3d}  {where}  {'ok  ' if r['success'] else 'FAIL'} {str(r.get('failure_reason')):10s} "
                  f"ik {r.get('ik_failures', 0):3d}  field {ps.get('field_calls', '-')}  recoveries {ps.get('recoveries', '-')}")


if __name__ == "__main__":
    main()
