"""Which stage does a SID config fail, and how often does the closed loop's retry save one? Per stage of
one cell, for each method config given:

    .venv/bin/python scripts/stage_retries.py --task T --setting S [--stream ST] [--seed 1000] \
        [--profile paper] [--results results | --file RECORDS.jsonl] METHOD[:HASH_PREFIX] [METHOD …]

For every stage: how many episodes reached it and passed it, its failures by reason, the median
field-norm at the stage's first field → policy handover (σ units; SID's ``policy_stats.handovers``),
and how many of the passes came after more than one handover in that stage — a *retry*: p_ID (or a
Recovery) sent the drifting policy back to the field and the policy's next try passed. An
ablation's fall can hide in that count (session 48: pnp_box without augmentation). Records are
chosen as in scripts/pair_configs.py. A reading aid for the closing notes; it tests nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def stage_rows(records: list[dict]) -> list[dict]:
    """Per stage: reached, passed, failure reasons, median first-handover norm, passes after a retry."""
    n_stages = max(len(r["stage_success"]) for r in records)
    rows = []
    for s in range(n_stages):
        reached = [r for r in records if all(r["stage_success"][:s])]
        passed = [r for r in reached if r["stage_success"][s]]
        hand = {id(r): [d for k, d in (r.get("policy_stats") or {}).get("handovers", []) if k == s] for r in reached}
        first = [h[0] for h in hand.values() if h]
        rows.append({"stage": s, "reached": len(reached), "passed": len(passed),
                     "fails": Counter(str(r.get("failure_reason")) for r in reached if not r["stage_success"][s]),
                     "handover_median": statistics.median(first) if first else None,
                     "retried": sum(len(hand[id(r)]) > 1 for r in passed)})
    return rows


def main(argv: list[str] | None = None) -> None:
    from scripts import pair_configs  # the cell's record selection, shared

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    pair_configs.cell_arguments(ap)
    ap.add_argument("methods", nargs="+")
    args = ap.parse_args(argv)
    for spec in args.methods:
        records, stream = pair_configs.cell_records(args, spec)
        cell = pair_configs.side(records, spec, args.task, args.setting, stream)
        print(f"{spec} ({cell.group[0]}) {args.task} {args.setting}@{stream}: {cell.k}/{cell.n} succeeded")
        for row in stage_rows(cell.records):
            fails = ", ".join(f"{n} {why}" for why, n in sorted(row["fails"].items())) or "none"
            hand = "-" if row["handover_median"] is None else f"{row['handover_median']:.3f}"
            print(f"  stage {row['stage']}: passed {row['passed']}/{row['reached']} (failed: {fails}); "
                  f"first handover ‖f‖ median {hand}; passes after a retry {row['retried']}")


if __name__ == "__main__":
    main()
