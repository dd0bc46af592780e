"""``bench plan``: the cells a paper table needs under a profile, what is already recorded, and
the hours the rest will take, projected from the wall times measured in existing records."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

from bench.contract import Profile, method_hash
from bench.paper import NOT_REIMPLEMENTED, TABLES, PaperTable
from bench.records import read_all
from bench.seeding import episode_seed


def episode_times(records: list[dict]) -> dict[tuple[str, str], float]:
    """Mean wall seconds of an episode per (method, task), over every record."""
    acc: dict[tuple[str, str], list[float]] = defaultdict(list)
    for r in records:
        acc[(r["method"], r["task"])].append(float(r["wall_s"]))
    return {k: sum(v) / len(v) for k, v in acc.items()}


def plan(tables: list[PaperTable], profile: Profile, base_seed: int, results: Path, trials: int | None = None) -> list[dict]:
    from bench.env_config import env_hash
    from bench.evaluator import default_methods, streams_for
    from bench.registry import load_method, registered

    records = read_all(results).records
    times = episode_times(records)
    have = {(r["method"], r["task"], r["setting"], r["stream"], r["trial"], r["seed"], r["method_hash"], r["env_hash"])
            for r in records if r.get("base_seed") == base_seed and r.get("profile") == profile.name}
    trials = trials or profile.trials
    reg = registered()
    rows = []
    for table in tables:
        for task, setting in table.columns:
            for name in ["expert", *table.numbers]:
                row = {"table": table.key, "task": task, "setting": setting, "method": name, "trials": trials}
                if name not in reg:
                    why = NOT_REIMPLEMENTED.get(name, "not registered yet")
                    rows.append({**row, "stream": "-", "remaining": None, "hours": None, "note": why})
                    continue
                m = load_method(name)
                if name not in default_methods(setting):
                    continue
                mh = method_hash(m)
                for stream in streams_for(m, setting):
                    eh = env_hash(task, setting, stream)
                    done = sum((name, task, setting, stream, i, episode_seed(task, setting, stream, i, base_seed), mh, eh) in have
                               for i in range(trials))
                    t = times.get((name, task))
                    note = "timing from records"
                    if t is None and ("expert", task) in times:
                        t, note = times[("expert", task)], "timing: the expert's episodes (a lower bound)"
                    elif t is None:
                        note = "no timing yet: run a few episodes first"
                    rem = trials - done
                    rows.append({**row, "stream": stream, "remaining": rem, "hours": None if t is None else rem * t / 3600,
                                 "note": note})
    return rows


def print_plan(rows: list[dict], profile: Profile, as_json: bool) -> None:
    if as_json:
        print(json.dumps(rows))
        return
    total = sum(r["hours"] or 0 for r in rows)
    unknown = sum(1 for r in rows if r["remaining"] and r["hours"] is None)
    print(f"{'table':15s} {'task':14s} {'setting':8s} {'method':22s} {'stream':10s} {'to run':>7s} {'hours':>6s}  note")
    for r in rows:
        rem = "-" if r["remaining"] is None else f"{r['remaining']}/{r['trials']}"
        hrs = "-" if r["hours"] is None else f"{r['hours']:.2f}"
        print(f"{r['table']:15s} {r['task']:14s} {r['setting']:8s} {r['method']:22s} {r['stream']:10s} {rem:>7s} {hrs:>6s}  {r['note']}")
    print(f"profile {profile.name}: {total:.1f} h of episodes on one worker (divide by --workers), "
          f"{unknown} cell(s) without a timing; training time not included")


def resolve_tables(names: list[str] | None) -> list[PaperTable]:
    from bench.paper import TABLE_ALIASES

    if not names:
        return list(TABLES.values())
    out = []
    for n in names:
        key = TABLE_ALIASES.get(n, n)
        if key not in TABLES:
            raise KeyError(f"unknown table {n!r}; choose from {', '.join([*TABLE_ALIASES, *TABLES])}")
        out.append(TABLES[key])
    return out
