"""Reading a cell's committed episode records after the run: the analyses behind ``bench compare`` and
``bench records``.

    bench compare --task T --setting S [--stream ST] [--seed 1000] [--profile paper]
                  [--results DIR | --file RECORDS.jsonl] METHOD[:HASH][@ENV] METHOD[:HASH][@ENV]
    bench records stages  --task T --setting S [cell options] METHOD[:HASH] [METHOD[:HASH] ...]
    bench records regions --task T --setting S [cell options] [--bins 4] [--list] METHOD[:HASH]
    bench records order --method M --task T [--setting id] [--seed 0] [--trials 10] [--profile paper]
                        [--part i/n] [--results DIR]
    bench records placement --task T [--results DIR]

*A side* (``METHOD[:HASH][@ENV]``) is one method config's records of one cell
(``<results>/runs/<task>_<setting>_seed<seed>_<profile>/episodes.jsonl``, or ``--file``): without a hash
prefix the records of the current code's method hash (a plugin's name, which the code does not
register: any hash, if there is only one); without ``@ENV`` (an env-hash prefix) those of the current
code's scene config. The stream is ``--stream`` or the paper rule's for the first method
(:func:`bench.paper.paper_stream`).

- :func:`compare`: two sides paired on the same episodes: successes with a Wilson 95 % interval, won /
  lost with McNemar's exact p (:func:`bench.tables.paired`: same trial and seed, same env config) and the
  trials that ran alike step for step (same success and length). Sides on different scene configs (a
  retrained baseline against its earlier-scene records, ``dp3 dp3@31a599``) start from the same seeds but
  not the same scene: no McNemar, only the count of trials alike.
- :func:`stage_rows`: per stage, how many episodes reached and passed it, its failures by reason, the
  median field norm at the stage's first field → policy handover (σ units; SID's
  ``policy_stats.handovers``) and the passes that came after more than one handover in the stage (a
  *retry*: p_ID or a Recovery sent the drifting policy back to the field and its next try passed).
- :func:`bins_along`: one side's episodes cut into equal-count bins along a placed object's x, y or yaw,
  with successes, timeouts and failures with IK failures per bin: which part of a region, not which
  policy decision, a failure belongs to.
- :func:`stage_order`: re-runs a cell's episodes exactly as the evaluator does (same jobs, seeds,
  observation path, cached checkpoint) and says per episode whether it reached the task's final state
  out of stage order (``final_state_step``; records made before that field existed lack it).
- :func:`placement_diff`: after a change to a task's regions or placement rules, re-draws every recorded
  episode of the task and counts, per setting@stream, the placements still where they were recorded.

Bad input raises :class:`RecordsError` with a one-line message; nothing here writes a file.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the heavy modules load when an analysis runs, not when the CLI builds its parser
    from bench.tables import Cell

COORDS = ("x", "y", "yaw")


class RecordsError(ValueError):
    """The records asked for do not exist or are ambiguous; the message is one line for the user."""


def _results_dir(results: str | Path | None) -> Path:
    """``results``, else the published records' directory (``$SID_BENCH_RESULTS`` or results/)."""
    from bench.evaluator import results_dir

    return results_dir(None if results is None else str(results), published=True)


# ------------------------------------------------------------------------------------ selecting a side
@dataclass(frozen=True)
class CellQuery:
    """Which cell's records: the file ``bench run`` wrote for (task, setting, base seed, profile) under
    ``results`` (default ``$SID_BENCH_RESULTS`` or ./results), or ``file`` (an experiment's copy)."""

    task: str
    setting: str
    stream: str | None = None
    seed: int = 1000
    profile: str = "paper"
    results: Path | None = None
    file: Path | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> CellQuery:
        return cls(args.task, args.setting, args.stream, args.seed, args.profile, args.results, args.file)

    def path(self) -> Path:
        if self.file is not None:
            return Path(self.file)
        from bench.contract import get_profile
        from bench.evaluator import run_dir_for
        from bench.records import RECORDS_NAME

        try:
            profile = get_profile(self.profile)
        except KeyError as e:
            raise RecordsError(str(e.args[0])) from None
        return run_dir_for(_results_dir(self.results), self.task, self.setting, self.seed, profile) / RECORDS_NAME

    def stream_for(self, spec: str) -> str:
        """``stream`` or the paper rule's stream for the method of side ``spec``."""
        from bench.paper import paper_stream

        return self.stream or paper_stream(spec.partition("@")[0].partition(":")[0], self.setting)

    def records(self) -> list[dict]:
        """Every record of the cell's file (all methods, all streams)."""
        path = self.path()
        if not path.exists() or path.is_dir():  # exists(): a pipe (--file <(cat a b)) is no regular file
            raise RecordsError(f"no records at {path}")
        out = []
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if line.strip():
                try:
                    out.append(json.loads(line))
                except ValueError:
                    raise RecordsError(f"{path}:{i}: not a JSON record") from None
        return out


def add_cell_arguments(ap: argparse.ArgumentParser) -> None:
    """The options that name one cell's records (:class:`CellQuery`)."""
    ap.add_argument("--task", required=True)
    ap.add_argument("--setting", required=True)
    ap.add_argument("--stream", default=None, help="default: the paper rule's stream for the first method (bench.paper.paper_stream)")
    ap.add_argument("--seed", type=int, default=1000, help="base seed of the records (default 1000)")
    ap.add_argument("--profile", default="paper", help="profile of the records (default paper)")
    ap.add_argument("--results", type=Path, default=None, help="results directory (default: $SID_BENCH_RESULTS or ./results)")
    ap.add_argument("--file", type=Path, default=None, help="an episodes.jsonl elsewhere (an experiment's copy) instead")


def select_side(records: list[dict], spec: str, task: str, setting: str, stream: str) -> Cell:
    """The records of side ``spec`` (``METHOD[:HASH_PREFIX][@ENV_PREFIX]``) in one stream, as a
    :class:`bench.tables.Cell`; :class:`RecordsError` when none match or a prefix is ambiguous."""
    from bench.tables import Cell, current_env_hash, current_method_hash

    body, _, env = spec.partition("@")
    method, _, prefix = body.partition(":")
    if not any(r.get("method") == method for r in records):
        known = sorted({str(r.get("method")) for r in records})
        raise RecordsError(f"unknown method {method!r}: no records of it in {task} {setting} (recorded: {', '.join(known) or 'none'})")
    prefix = prefix or (current_method_hash(method) or "")
    env = env or current_env_hash(task, setting, stream) or ""
    mine = [r for r in records if r["method"] == method and r["stream"] == stream
            and r["method_hash"].startswith(prefix) and r["env_hash"].startswith(env)]
    if not mine:
        raise RecordsError(f"no records of {body} in {task} {setting}@{stream} (env {env or 'any'})")
    for key in ("method_hash", "env_hash"):
        hashes = {r[key] for r in mine}
        if len(hashes) > 1:
            raise RecordsError(f"{body}@{env} matches {key.replace('_', ' ')}es {sorted(hashes)}: give a longer prefix")
    return Cell(method, task, setting, stream, mine)


def load_side(query: CellQuery, spec: str) -> tuple[Cell, str]:
    """Side ``spec`` of the cell ``query`` names, and the stream it was read from."""
    stream = query.stream_for(spec)
    return select_side(query.records(), spec, query.task, query.setting, stream), stream


# ------------------------------------------------------------------------------------------ compare
@dataclass
class Comparison:
    """Two sides of one cell on the same episodes."""

    spec_a: str
    spec_b: str
    a: Cell
    b: Cell
    common: int  # trials both sides ran (same trial index and seed)
    alike: int  # of those, the ones with the same success and length
    won: int | None = None  # a succeeded, b did not (None: different scene configs, not paired)
    lost: int | None = None
    pairs: int | None = None

    @property
    def same_scene(self) -> bool:
        return self.a.group[1] == self.b.group[1]

    @property
    def p(self) -> float | None:
        from bench.stats import mcnemar_exact

        return None if self.won is None else mcnemar_exact(self.won, self.lost)

    def lines(self) -> list[str]:
        from bench.stats import wilson

        out = []
        for spec, c in ((self.spec_a, self.a), (self.spec_b, self.b)):
            lo, hi = wilson(c.k, c.n)
            out.append(f"{spec} ({c.group[0]}): {c.k}/{c.n} = {100 * c.rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]")
        if not self.same_scene:
            out.append(f"scene configs differ (env {self.a.group[1]} / {self.b.group[1]}): the same seeds, not the same "
                       f"episodes, so no McNemar; {self.alike} of {self.common} trials alike step for step")
        else:
            out.append(f"paired {self.pairs}: {self.spec_a} won {self.won}, lost {self.lost}, McNemar p = {self.p:.2g}; "
                       f"{self.alike} alike step for step")
        return out


def compare(query: CellQuery, spec_a: str, spec_b: str) -> Comparison:
    """Pair side ``spec_a`` with side ``spec_b`` (both in the stream of ``spec_a``)."""
    from bench.tables import paired

    records = query.records()
    stream = query.stream_for(spec_a)
    a, b = (select_side(records, s, query.task, query.setting, stream) for s in (spec_a, spec_b))
    ra = {(r["trial"], r["seed"]): (r["success"], r["steps"]) for r in a.records}
    rb = {(r["trial"], r["seed"]): (r["success"], r["steps"]) for r in b.records}
    both = ra.keys() & rb.keys()
    out = Comparison(spec_a, spec_b, a, b, len(both), sum(ra[k] == rb[k] for k in both))
    if out.same_scene:
        out.won, out.lost, out.pairs = paired(a, b)
    return out


# ------------------------------------------------------------------------------------------- stages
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


def stage_lines(query: CellQuery, spec: str) -> list[str]:
    """``bench records stages``' printout for one side."""
    cell, stream = load_side(query, spec)
    out = [f"{spec} ({cell.group[0]}) {query.task} {query.setting}@{stream}: {cell.k}/{cell.n} succeeded"]
    for row in stage_rows(cell.records):
        fails = ", ".join(f"{n} {why}" for why, n in sorted(row["fails"].items())) or "none"
        hand = "-" if row["handover_median"] is None else f"{row['handover_median']:.3f}"
        out.append(f"  stage {row['stage']}: passed {row['passed']}/{row['reached']} (failed: {fails}); "
                   f"first handover ‖f‖ median {hand}; passes after a retry {row['retried']}")
    return out


# ------------------------------------------------------------------------------------------ regions
def bins_along(records: list[dict], key: str, coord: int, n_bins: int) -> list[dict]:
    """Equal-count bins of ``records`` along placement[key][coord]: range, n, successes, timeouts, with IK failures."""
    import numpy as np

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


def region_lines(query: CellQuery, spec: str, n_bins: int = 4, listing: bool = False) -> list[str]:
    """``bench records regions``' printout: per placed object and coordinate, the bins; with ``listing``
    also every episode sorted by the first object's y."""
    if n_bins < 1:
        raise RecordsError(f"--bins {n_bins}: expected ≥ 1")
    cell, stream = load_side(query, spec)
    recs = [r for r in cell.records if r.get("placement")]
    if not recs:
        raise RecordsError(f"{spec}'s records in {query.task} {query.setting} carry no placements")
    out = [f"{spec} ({cell.group[0]}) {query.task} {query.setting}@{stream}: {cell.k}/{cell.n} succeeded"]
    keys = list(recs[0]["placement"])
    for key in keys:
        for c, name in enumerate(COORDS):
            row = "  ".join(f"[{b['lo']:+.3f}, {b['hi']:+.3f}] {b['success']}/{b['n']} (fail: {b['timeouts']} timeout, "
                            f"{b['ik']} IK)" for b in bins_along(recs, key, c, n_bins))
            out.append(f"{key:>8s} {name:3s}  {row}")
    if listing:
        for r in sorted(recs, key=lambda r: r["placement"][keys[0]][1]):
            where = "  ".join(f"{k} " + " ".join(f"{v:+.3f}" for v in r["placement"][k]) for k in keys)
            ps = r.get("policy_stats") or {}
            out.append(f"trial {r['trial']:3d}  {where}  {'ok  ' if r['success'] else 'FAIL'} {str(r.get('failure_reason')):10s} "
                       f"ik {r.get('ik_failures', 0):3d}  field {ps.get('field_calls', '-')}  recoveries {ps.get('recoveries', '-')}")
    return out


# -------------------------------------------------------------------------- re-running and re-drawing
def parse_part(part: str) -> tuple[int, int]:
    """``"i/n"`` → (i, n) with 0 ≤ i < n."""
    try:
        i, n = (int(x) for x in part.split("/"))
    except ValueError:
        raise RecordsError(f"--part {part!r}: expected i/n (e.g. 0/2)") from None
    if not 0 <= i < n:
        raise RecordsError(f"--part {part!r}: expected 0 ≤ i < n")
    return i, n


def _check_task(task: str) -> None:
    import tasks

    try:
        tasks.get_task(task)
    except KeyError as e:
        raise RecordsError(str(e.args[0])) from None


def stage_order(method: str, task: str, setting: str = "id", trials: int = 10, seed: int = 0, profile: str = "paper",
                part: str = "0/1", results: str | Path | None = None) -> Iterator[dict]:
    """Re-run every n-th episode from the i-th (``part`` "i/n") of the cell and yield, per episode, the
    in-order outcome, whether its stage steps match the committed record of the same method hash (None:
    no record), and whether (and when first) the task's final check held in any order. Bad input raises
    before the first episode runs."""
    from bench import evaluator
    from bench.contract import get_profile
    from bench.registry import load_method
    from tasks.settings import get_setting

    i, n = parse_part(part)
    _check_task(task)
    try:
        get_setting(setting)
        m, prof = load_method(method), get_profile(profile)
        cells = evaluator.plan_cells([m], task, setting, trials, seed, prof, set())
    except (KeyError, evaluator.EvaluationError) as e:
        raise RecordsError(str(e.args[0]) if e.args else str(e)) from None
    path = evaluator.run_dir_for(_results_dir(results), task, setting, seed, prof) / "episodes.jsonl"

    def run() -> Iterator[dict]:
        recorded = {}
        if path.exists():
            for line in path.read_text().splitlines():
                r = json.loads(line)
                if r["method"] == m.name and r["method_hash"] == cells[0].method_hash:
                    recorded[r["trial"]] = r
        for cell in cells:
            for job in cell.jobs[i::n]:
                _, r = evaluator.run_job(job)
                rec = recorded.get(job.index)
                yield {"trial": job.index, "stream": job.stream, "success": r["success"], "stage_steps": r["stage_steps"],
                       "matches_record": None if rec is None else rec["stage_steps"] == r["stage_steps"],
                       "final_state_success": r["final_state_success"], "final_state_step": r["final_state_step"]}

    return run()


def placement_diff(task: str, results: str | Path | None = None) -> dict[str, tuple[int, int]]:
    """Per "setting@stream": (recorded placements the current code still draws, to the records' 4
    decimals; episodes recorded), over every record of ``task`` under ``<results>/runs/``."""
    import numpy as np

    from bench.episode import make_env
    from bench.seeding import episode_seed

    _check_task(task)
    root = _results_dir(results)
    recorded: dict[tuple, dict] = {}
    for f in sorted(root.glob("runs/*/episodes.jsonl")):
        for line in f.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if r["task"] == task:
                    recorded[(r["setting"], r["stream"], r["base_seed"], r["trial"])] = r["placement"]
    if not recorded:
        raise RecordsError(f"no records of {task} under {root}/runs")
    envs, counts = {}, {}
    try:
        for (setting, stream, base, i), placed in sorted(recorded.items()):
            if (setting, stream) not in envs:
                envs[(setting, stream)] = make_env(task, setting, stream)
            env = envs[(setting, stream)]
            env.reset(seed=episode_seed(task, setting, stream, i, base), options={"episode_index": i})
            now = env.unwrapped.placement.objects
            same = all(np.allclose(np.round(now[k], 4), v, atol=1.5e-4) for k, v in placed.items())
            c = counts.setdefault(f"{setting}@{stream}", [0, 0])
            c[0], c[1] = c[0] + same, c[1] + 1
    finally:
        for env in envs.values():
            env.close()
    return {k: (same, n) for k, (same, n) in sorted(counts.items())}
