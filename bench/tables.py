"""``bench tables``: the paper's tables regenerated from per-episode records only (docs/design.md §10).

Writes into ``<results>/tables/`` (Markdown, LaTeX, CSV each) and ``<results>/figures/`` (PNG):

- ``table1_static``, ``table2_dynamic``, ``table3_clutter``: success rate, n and the 95 % Wilson
  interval per (method, task, setting); the paper's number beside it; "—" with the reason where
  there are no records. A cell is read from the stream of the paper's rule (``bench.paper.paper_stream``).
- ``stages``: per-stage success and Average Length of the multi-stage tasks, every stream.
- ``comparisons``: every pair of methods on the paired episodes of a stream, McNemar's exact p.
- ``claims``: the paper's stated orderings (``bench.paper.CLAIMS``) checked per task and pooled.
- ``ood_drop``: each method's ID → OOD drop per task (Q1), with Newcombe's 95 % interval of the
  difference (ID and OOD are different episodes: independent rates, not paired).
- ``cells``: every (method, task, setting, stream) with records, whether in a paper table or not.

Records of one cell with different method-config hash, env-config hash, demo set or profile are
never merged: the group recorded on the current code's scene config (env hash) and method config
(method hash, for a registered method) with the most records is shown and the others are listed in
a footnote. A cell whose records all predate the current scene config (a task's region or rule
changed since) or the current method config (e.g. SID's perception model, ``SIDConfig.perception_rev``)
is still shown, marked † with both hashes.
"""

from __future__ import annotations

import csv
import io
import json
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache, cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from bench.atomic import write_text_atomic
from bench.paper import CLAIMS, NOT_REIMPLEMENTED, PAPER_LABEL, TABLES, PaperTable, method_label, paper_stream
from bench.records import CELL_FIELDS, GROUP_FIELDS, final_state_successes, frame, read_all
from bench.seeding import REPORT_BASE_SEED
from bench.stats import mcnemar_exact, newcombe_diff, wilson

ALPHA = 0.05


@dataclass
class Cell:
    method: str
    task: str
    setting: str
    stream: str
    records: list[dict]
    ignored: list[tuple[tuple, int]] = field(default_factory=list)  # (group key, n) of other configs
    current_env: str | None = None  # the env hash the current code gives this (task, setting, stream)
    current_method: str | None = None  # the method hash the current code gives this method (None: not registered)

    @cached_property
    def frame(self) -> pd.DataFrame:
        """The cell's records, one row per episode (``bench.records.frame``)."""
        return frame(self.records)

    @property
    def n(self) -> int:
        return len(self.records)

    @property
    def k(self) -> int:
        """Headline successes (records are read scored by one rule: bench.scoring)."""
        return sum(bool(r["success"]) for r in self.records)

    @property
    def rate(self) -> float:
        return self.k / self.n if self.n else float("nan")

    @property
    def group(self) -> tuple:
        r = self.records[0]
        return r["method_hash"], r["env_hash"], r["demo_set"], r["profile"]

    @property
    def revisions(self) -> list[str]:
        return sorted({r["git_rev"] for r in self.records})

    @property
    def stale_env(self) -> bool:
        """Recorded on another scene config than the current code's (None: unknown task, not judged)."""
        return bool(self.records) and self.current_env is not None and self.group[1] != self.current_env

    @property
    def stale_method(self) -> bool:
        """Recorded on another method config than the current code's (None: a plugin, not judged)."""
        return bool(self.records) and self.current_method is not None and self.group[0] != self.current_method

    @property
    def stale(self) -> bool:
        return self.stale_env or self.stale_method


@cache
def current_env_hash(task: str, setting: str, stream: str) -> str | None:
    """The env-config hash the current code gives (task, setting, stream); None for a task or setting
    it does not know (records of a plugin's own scene)."""
    from bench.env_config import env_hash

    try:
        return env_hash(task, setting, stream)
    except (KeyError, ValueError):
        return None


@cache
def current_method_hash(method: str) -> str | None:
    """The method-config hash the current code gives a registered method; None for a name it does not
    register (a plugin's records)."""
    from bench.contract import method_hash
    from bench.registry import load_method, registered

    if method not in registered():
        return None
    try:
        return method_hash(load_method(method))
    except KeyError:
        return None


def group_cells(records: list[dict], base_seed: int,
                current_env: Callable[[str, str, str], str | None] = current_env_hash,
                current_method: Callable[[str], str | None] = current_method_hash) -> dict[tuple, Cell]:
    """(method, task, setting, stream) → the cell's records of one config group (see module doc);
    ``current_env(task, setting, stream)`` and ``current_method(method)`` give the env and method
    hashes that count as current."""
    df = frame(records)  # row i is records[i]
    df = df[df["base_seed"] == base_seed]
    if df.empty:
        return {}
    # a key recorded twice counts once (the later record)
    df = df.drop_duplicates([*CELL_FIELDS, *GROUP_FIELDS, "trial", "seed"], keep="last")
    groups = df.groupby([*CELL_FIELDS, *GROUP_FIELDS], sort=False).agg(n=("trial", "size"), last=("finished_utc", "max"))
    groups = groups.reset_index()
    envs = {c: current_env(*c) for c in groups[["task", "setting", "stream"]].drop_duplicates().itertuples(index=False)}
    methods = {m: current_method(m) for m in groups["method"].unique()}
    groups["cur_env"] = [envs[(t, s, st)] for t, s, st in zip(groups["task"], groups["setting"], groups["stream"], strict=True)]
    groups["cur_method"] = groups["method"].map(methods)
    groups["env_ok"] = groups["env_hash"] == groups["cur_env"]
    groups["method_ok"] = groups["cur_method"].isna() | (groups["method_hash"] == groups["cur_method"])
    # rank a cell's groups: current scene config, current method config, most records, most recent
    groups = groups.sort_values(["env_ok", "method_ok", "n", "last"], ascending=False)
    by_group = df.groupby([*CELL_FIELDS, *GROUP_FIELDS], sort=False)
    out = {}
    for cell, ranked in groups.groupby(list(CELL_FIELDS), sort=False):
        best = ranked.iloc[0]
        rows = by_group.get_group(tuple(best[list(CELL_FIELDS + GROUP_FIELDS)])).sort_values("trial")
        out[cell] = Cell(*cell, records=[records[i] for i in rows.index],
                         ignored=[(tuple(g[list(GROUP_FIELDS)]), int(g["n"])) for _, g in ranked.iloc[1:].iterrows()],
                         current_env=best["cur_env"], current_method=None if pd.isna(best["cur_method"]) else best["cur_method"])
    return out


# ---------------------------------------------------------------------------------------------- output
@dataclass
class Grid:
    """A table: header row, rows of cell strings, footnotes, and flat CSV rows."""

    key: str
    title: str
    header: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    csv_rows: list[dict] = field(default_factory=list)

    def markdown(self, preamble: str) -> str:
        lines = [f"# {self.title}", "", preamble, "", "| " + " | ".join(self.header) + " |",
                 "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines) + "\n"

    def latex(self, preamble: str) -> str:
        def esc(s: str) -> str:
            return (s.replace("\\", "\\textbackslash{}").replace("&", "\\&").replace("%", "\\%").replace("_", "\\_")
                    .replace("#", "\\#").replace("π", "$\\pi$").replace("—", "--").replace("·", "$\\cdot$")
                    .replace("≥", "$\\geq$").replace("<", "$<$").replace(">", "$>$"))

        lines = [f"% {preamble}", "\\begin{table}[t]", "\\centering\\footnotesize", f"\\caption{{{esc(self.title)}}}",
                 f"\\begin{{tabular}}{{l{'c' * (len(self.header) - 1)}}}", "\\toprule",
                 " & ".join(esc(h) for h in self.header) + " \\\\", "\\midrule"]
        lines += [" & ".join(esc(c) for c in r) + " \\\\" for r in self.rows]
        lines += ["\\bottomrule", "\\end{tabular}"]
        lines += [f"% {n}" for n in self.notes]
        lines += ["\\end{table}"]
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        buf = io.StringIO()
        if self.csv_rows:
            fields = list(dict.fromkeys(k for r in self.csv_rows for k in r))
            w = csv.DictWriter(buf, fieldnames=fields)
            w.writeheader()
            w.writerows(self.csv_rows)
        return buf.getvalue()


def _pct(x: float) -> str:
    return f"{100 * x:.0f}"


def cell_text(c: Cell | None, paper: int | None, reason: str | None, in_paper: bool) -> str:
    ref = "" if not in_paper else (" · paper N/A" if paper is None else f" · paper {paper}")
    if c is None or c.n == 0:
        return f"—{f' ({reason})' if reason else ''}{ref}"
    lo, hi = wilson(c.k, c.n)
    return f"{_pct(c.rate)} [{_pct(lo)}, {_pct(hi)}] n={c.n}{_marks(c)}{ref}"


def _marks(c: Cell) -> str:
    """``*``: records of other configs left out; ``†``: recorded on an earlier scene or method config."""
    return ("*" if c.ignored else "") + ("†" if c.stale else "")


def _csv_row(table: str, method: str, task: str, setting: str, stream: str, c: Cell | None, paper) -> dict:
    row = {"table": table, "method": method, "task": task, "setting": setting, "stream": stream,
           "n": 0, "successes": 0, "rate": "", "wilson_lo": "", "wilson_hi": "", "paper": "" if paper is None else paper,
           "method_hash": "", "env_hash": "", "demo_set": "", "profile": "", "git_revs": "", "other_configs": 0,
           "stale_env": "", "stale_method": ""}
    if c is not None and c.n:
        lo, hi = wilson(c.k, c.n)
        mh, eh, ds, pr = c.group
        row.update(n=c.n, successes=c.k, rate=round(c.rate, 4), wilson_lo=round(lo, 4), wilson_hi=round(hi, 4),
                   method_hash=mh, env_hash=eh, demo_set=ds, profile=pr, git_revs=" ".join(c.revisions),
                   other_configs=sum(n for _, n in c.ignored), stale_env=int(c.stale_env),
                   stale_method=int(c.stale_method))
    return row


def _ignored_note(c: Cell) -> str:
    others = ", ".join(f"method {g[0]} / env {g[1]} / demos {g[2]} / {g[3]}: n={n}" for g, n in c.ignored)
    return (f"* {c.method} {c.task} {c.setting}@{c.stream}: shows config method {c.group[0]} / env {c.group[1]}; "
            f"records of other configs not merged: {others}")


def _stale_note(c: Cell) -> str:
    parts = (["scene config"] if c.stale_env else []) + (["method config"] if c.stale_method else [])
    return (f"† {c.method} {c.task} {c.setting}@{c.stream}: recorded on an earlier {' and '.join(parts)} (the CSV names "
            "both hashes; docs/changelog.md what changed): re-run it with `bench run` to measure the current code")


def _cell_notes(c: Cell) -> list[str]:
    return ([_ignored_note(c)] if c.ignored else []) + ([_stale_note(c)] if c.stale else [])


def row_label(method: str, cells: dict[tuple, Cell]) -> str:
    """A table row's name: the method and its perception, as its records declare it."""
    return method_label(method, {str(c.records[0].get("perception")) for k, c in cells.items() if k[0] == method and c.n})


def _methods_for(table: PaperTable, cells: dict[tuple, Cell]) -> list[str]:
    """The rows of a paper table: the expert, the paper's methods, then the other methods with
    records in its settings; a variant of a row (``sid-closed-icp``) right after its base row."""
    settings = set(table.settings)
    extra = sorted({m for (m, t, s, _) in cells if s in settings} - set(table.numbers) - {"expert"})
    rows = ["expert", *table.numbers]
    for m in extra:
        base = next((b for b in sorted(rows, key=len, reverse=True) if m.startswith(b + "-")), None)
        if base is None:
            rows.append(m)
        else:  # after the base row and the variants already placed behind it
            i = rows.index(base) + 1
            while i < len(rows) and rows[i].startswith(base + "-"):
                i += 1
            rows.insert(i, m)
    return rows


def training_flatness(results: Path, cells: dict[tuple, Cell]) -> dict[tuple[str, str], float]:
    """(method, task) → the flatness ratio of the training behind the method's records of the task:
    from ``<results>/baselines/<method>/<task>_report.json`` (``bench report train``), used only when
    the report's demo set is the one the cell's records were trained on."""
    out = {}
    for (m, t, _, _), c in cells.items():
        p = Path(results) / "baselines" / m / f"{t}_report.json"
        if (m, t) in out or not c.n or not p.is_file():
            continue
        rep = json.loads(p.read_text())
        if rep.get("method") == m and rep.get("demo_set") == c.group[2] and "ratio" in rep.get("flatness", {}):
            out[(m, t)] = float(rep["flatness"]["ratio"])
    return out


def flatness_note(table: PaperTable, flatness: dict[tuple[str, str], float]) -> list[str]:
    parts = []
    for m in dict.fromkeys(m for m, _ in flatness):
        per = [f"{t} {flatness[(m, t)]:.2f}" for t in table.tasks if (m, t) in flatness]
        if per:
            parts.append(f"{PAPER_LABEL.get(m, m)}: " + ", ".join(per))
    if not parts:
        return []
    return ["Training flatness of the rows trained here (mean loss over the second half of the last 20 % of "
            "training / over its first half; 1.00 = flat; the budgets are CPU-limited, docs/baselines.md): "
            + "; ".join(parts) + "."]


def paper_grid(table: PaperTable, cells: dict[tuple, Cell], flatness: dict[tuple[str, str], float] | None = None) -> Grid:
    header = ["Method", *[f"{t} {s.upper() if s in ('id', 'ood') else s}" for t, s in table.columns]]
    g = Grid(table.key, table.title, header)
    for m in _methods_for(table, cells):
        row = [row_label(m, cells) + (f" ({NOT_REIMPLEMENTED[m]})" if m in NOT_REIMPLEMENTED else "")]
        for t, s in table.columns:
            stream = paper_stream(m, s)
            c = cells.get((m, t, s, stream))
            paper = table.numbers.get(m, {}).get((t, s))
            row.append(cell_text(c, paper, None, in_paper=m in table.numbers))
            g.csv_rows.append(_csv_row(table.key, m, t, s, stream, c, paper))
            if c is not None:
                g.notes += _cell_notes(c)
        g.rows.append(row)
    g.notes.insert(0, "Cell: success % [95 % Wilson interval] n=episodes · the paper's number (50 real-robot trials). "
                      "dynamic/clutter cells are read from the paper rule's stream: ACT, DP3, π0.5 @id, the others @workspace. "
                      "— : no records at this base seed (`bench run --task T --setting S --method M --seed SEED`). "
                      "* : records of other configs left out; † : recorded on an earlier scene or method config (notes below).")
    g.notes[1:1] = flatness_note(table, flatness or {})
    return g


def stages_grid(cells: dict[tuple, Cell]) -> Grid:
    import tasks

    g = Grid("stages", "Per-stage success and Average Length (multi-stage tasks)",
             ["Task", "Method", "Setting", "n", "Per-stage success % (stage: object/task key)", "Average Length",
              "Success %", "In order %", "Final state, any order %"])
    for (m, t, s, st), c in sorted(cells.items(), key=lambda kv: (kv[0][1], kv[0][0], kv[0][2], kv[0][3])):
        if c.n == 0 or c.records[0]["n_stages"] < 2:
            continue
        k = c.records[0]["n_stages"]
        try:
            stages = [f"{x.object_key}/{x.task_key}" for x in tasks.get_task(t).env_cls.stages]
        except KeyError:
            stages = []
        if len(stages) != k:
            stages = [f"stage {j + 1}" for j in range(k)]
        per = np.stack(c.frame["stage_success"].to_list()).mean(axis=0)[:len(stages)].tolist()
        al = float(c.frame["average_length"].mean())
        fs = final_state_rate(c)
        in_order = float(c.frame["in_order_success"].astype(bool).mean())
        g.rows.append([t, row_label(m, cells), f"{s}@{st}", str(c.n),
                       " · ".join(f"{name} {_pct(p)}" for name, p in zip(stages, per, strict=False)), f"{al:.2f} / {len(stages)}",
                       _pct(c.rate), _pct(in_order), "—" if fs is None else _pct(fs)])
        g.csv_rows.append({"task": t, "method": m, "setting": s, "stream": st, "n": c.n,
                           **{f"stage_{j}": round(p, 4) for j, p in enumerate(per)}, "average_length": round(al, 4),
                           "success_rate": round(c.rate, 4), "in_order_rate": round(in_order, 4),
                           "final_state_rate": "" if fs is None else round(fs, 4)})
    g.notes.append("Success: the headline, as in Tables I–III — the task's final check held, in any stage order (the "
                   "paper's rule), or for a task whose definition includes the order (multi_pnp_box) every stage in order. "
                   "Per-stage success, Average Length and In order count stages in order (CALVIN; docs/protocol.md, "
                   "Success). Final state, any order: the final check held at some step; — where the cell's records "
                   "predate the field.")
    return g


def final_state_rate(c: Cell) -> float | None:
    """Fraction of the cell's episodes whose task final check held at some step, in any stage order;
    None when a record lacks the field (recorded before it existed)."""
    k = final_state_successes(c.records) if c.n else None
    return None if k is None else k / c.n


def paired(a: Cell, b: Cell) -> tuple[int, int, int]:
    """(only a succeeded, only b succeeded, pairs) over the episodes both ran (same trial and seed)."""
    if a.group[1] != b.group[1] or not a.n or not b.n:
        return 0, 0, 0  # different env configs: not the same episodes
    cols = ["trial", "seed", "success"]
    both = a.frame[cols].merge(b.frame[cols], on=["trial", "seed"], suffixes=("_a", "_b"))
    sa, sb = both["success_a"].astype(bool), both["success_b"].astype(bool)
    return int((sa & ~sb).sum()), int((sb & ~sa).sum()), len(both)


def comparisons_grid(cells: dict[tuple, Cell]) -> Grid:
    g = Grid("comparisons", "Paired comparisons (same episodes of a stream), McNemar's exact test",
             ["Task", "Setting", "A", "B", "pairs", "A %", "B %", "only A", "only B", "p"])
    by_stream = defaultdict(list)
    for c in cells.values():
        by_stream[(c.task, c.setting, c.stream)].append(c)
    for (t, s, st), cs in sorted(by_stream.items()):
        cs = sorted(cs, key=lambda c: c.method)
        for i, a in enumerate(cs):
            for b in cs[i + 1:]:
                only_a, only_b, n = paired(a, b)
                if n == 0:
                    continue
                p = mcnemar_exact(only_a, only_b)
                g.rows.append([t, f"{s}@{st}", a.method, b.method, str(n), _pct(a.rate), _pct(b.rate), str(only_a), str(only_b),
                               f"{p:.3g}"])
                g.csv_rows.append({"task": t, "setting": s, "stream": st, "a": a.method, "b": b.method, "pairs": n,
                                   "a_rate": round(a.rate, 4), "b_rate": round(b.rate, 4), "only_a": only_a, "only_b": only_b,
                                   "p_mcnemar": p})
    return g


def verdict(only_better: int, only_worse: int, pairs: int) -> tuple[str, float | None]:
    if pairs == 0:
        return "— no paired records", None
    p = mcnemar_exact(only_better, only_worse)
    if p < ALPHA:
        return ("holds" if only_better > only_worse else "contradicted"), p
    return "undecided", p


def claims_grid(cells: dict[tuple, Cell]) -> Grid:
    g = Grid("claims", "The paper's stated orderings, checked on paired episodes (McNemar exact, p < 0.05)",
             ["Claim", "Task", "pairs", "better %", "worse %", "only better", "only worse", "p", "verdict", "paper says"])
    tasks_all = sorted({t for (_, t, _, _) in cells})
    for cl in CLAIMS:
        tot_b = tot_w = tot_n = 0
        for t in tasks_all:
            a, b = cells.get((cl.better, t, cl.setting, cl.stream)), cells.get((cl.worse, t, cl.setting, cl.stream))
            if a is None or b is None:
                continue
            ob, ow, n = paired(a, b)
            tot_b, tot_w, tot_n = tot_b + ob, tot_w + ow, tot_n + n
            v, p = verdict(ob, ow, n)
            g.rows.append([cl.text, t, str(n), _pct(a.rate), _pct(b.rate), str(ob), str(ow), "" if p is None else f"{p:.3g}", v,
                           cl.source])
            g.csv_rows.append({"claim": cl.text, "task": t, "pairs": n, "only_better": ob, "only_worse": ow, "p": p, "verdict": v})
        v, p = verdict(tot_b, tot_w, tot_n)
        g.rows.append([cl.text, "all tasks (pooled)", str(tot_n), "", "", str(tot_b), str(tot_w), "" if p is None else f"{p:.3g}",
                       v, cl.source])
        g.csv_rows.append({"claim": cl.text, "task": "all", "pairs": tot_n, "only_better": tot_b, "only_worse": tot_w, "p": p,
                           "verdict": v})
    return g


def ood_drop_grid(cells: dict[tuple, Cell]) -> Grid:
    g = Grid("ood_drop", "ID → OOD drop per method and task (Q1), points with Newcombe's 95 % interval",
             ["Method", "Task", "ID %", "OOD %", "drop [95 % CI]", "paper drop"])
    t1 = TABLES["table1_static"]
    for (m, t, s, st), c_id in sorted(cells.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        c_ood = cells.get((m, t, "ood", "ood"))
        if (s, st) != ("id", "id") or c_ood is None:
            continue
        lo, hi = newcombe_diff(c_id.k, c_id.n, c_ood.k, c_ood.n)
        d = c_id.rate - c_ood.rate
        p_id, p_ood = t1.numbers.get(m, {}).get((t, "id")), t1.numbers.get(m, {}).get((t, "ood"))
        paper = None if p_id is None or p_ood is None else p_id - p_ood
        g.rows.append([row_label(m, cells), t, f"{_pct(c_id.rate)} n={c_id.n}{_marks(c_id)}",
                       f"{_pct(c_ood.rate)} n={c_ood.n}{_marks(c_ood)}", f"{_pct(d)} [{_pct(lo)}, {_pct(hi)}]",
                       "" if paper is None else str(paper)])
        g.csv_rows.append({"method": m, "task": t, "n_id": c_id.n, "k_id": c_id.k, "n_ood": c_ood.n, "k_ood": c_ood.k,
                           "drop": round(d, 4), "newcombe_lo": round(lo, 4), "newcombe_hi": round(hi, 4),
                           "paper_drop": "" if paper is None else paper, "stale": int(c_id.stale or c_ood.stale)})
        g.notes += _cell_notes(c_id) + _cell_notes(c_ood)
    g.notes.insert(0, "drop = ID rate − OOD rate in points; an interval above 0 says the method degrades out of "
                      "distribution beyond chance. * : records of other configs left out; † : recorded on an earlier "
                      "scene or method config (notes below).")
    return g


def cells_grid(cells: dict[tuple, Cell]) -> Grid:
    g = Grid("cells", "Every cell with records", ["Method", "Task", "Setting", "n", "Success % [95 % CI]", "Avg Len",
                                                  "median steps", "failures", "revisions"])
    for (m, t, s, st), c in sorted(cells.items(), key=lambda kv: (kv[0][1], kv[0][2], kv[0][3], kv[0][0])):
        lo, hi = wilson(c.k, c.n)
        reasons = c.frame["failure_reason"].dropna()
        fails = reasons[reasons != ""].str.split(":").str[0].value_counts().to_dict()
        steps = sorted(c.frame["steps"])
        al = float(c.frame["average_length"].mean())
        g.rows.append([m, t, f"{s}@{st}", str(c.n), f"{_pct(c.rate)} [{_pct(lo)}, {_pct(hi)}]" + _marks(c),
                       f"{al:.2f}", str(steps[c.n // 2]), ", ".join(f"{k} {v}" for k, v in sorted(fails.items())) or "-",
                       " ".join(c.revisions)])
        g.csv_rows.append(_csv_row("cells", m, t, s, st, c, None))
        g.notes += _cell_notes(c)
    return g


HEADLINE_METHODS = ("sid-closed", "sid-open", "mt3", "ret-bc", "dp3", "act", "expert")


def compact_grid(key: str, title: str, cols: list[tuple[str, str]], cells: dict[tuple, Cell],
                 methods: list[str]) -> Grid:
    """Success % per method and (task, setting) column, ours / the paper's: the form the README and
    the reproduction report embed (the full cells, with intervals and n, are in the paper tables)."""
    g = Grid(key, title, ["Method", *[f"{t} {s}" for t, s in cols]])
    for m in methods:
        row, any_cell = [row_label(m, cells)], False
        for t, s in cols:
            c = cells.get((m, t, s, paper_stream(m, s)))
            paper = next((tb.numbers.get(m, {}).get((t, s)) for tb in TABLES.values() if (t, s) in tb.columns), None)
            any_cell |= c is not None and c.n > 0
            row.append(("—" if c is None or not c.n else f"{_pct(c.rate)}{_marks(c)}") + ("" if paper is None else f" / {paper}"))
            g.csv_rows.append(_csv_row(key, m, t, s, paper_stream(m, s), c, paper))
        if any_cell or any(m in tb.numbers for tb in TABLES.values()):
            g.rows.append(row)
    g.notes.append("ours / paper, success %. Ours: the published base seed, n in the full table (50 paired episodes "
                   "a cell unless it says otherwise); the paper's: 50 real-robot trials. dynamic and clutter: ACT and "
                   "DP3 @id, the others @workspace (the paper's rule). — : no records; † : recorded on an earlier scene or "
                   "method config, to be re-run (the full table's notes say which).")
    return g


def headline_grid(cells: dict[tuple, Cell]) -> Grid:
    """The README's results table: Table I's OOD columns and Table II's dynamic columns."""
    cols = [(t, s) for t, s in TABLES["table1_static"].columns if s == "ood"] + list(TABLES["table2_dynamic"].columns)
    return compact_grid("headline", "Headline: success % in OOD (Table I) and dynamic (Table II), ours / paper", cols,
                        cells, list(HEADLINE_METHODS))


def compact_table_grid(table: PaperTable, cells: dict[tuple, Cell]) -> Grid:
    return compact_grid(f"{table.key}_compact", f"{table.title} (ours / paper)", list(table.columns), cells,
                        _methods_for(table, cells))


def claims_summary_grid(cells: dict[tuple, Cell]) -> Grid:
    """One row per paper claim, pooled over tasks (the per-task rows are in ``claims``)."""
    full = claims_grid(cells)
    g = Grid("claims_summary", "The paper's claims, pooled over tasks (McNemar exact, p < 0.05)",
             ["Claim", "pairs", "only better", "only worse", "p", "verdict", "paper says"])
    g.rows = [[r[0], r[2], r[5], r[6], r[7], r[8], r[9]] for r in full.rows if r[1] == "all tasks (pooled)"]
    g.csv_rows = [r for r in full.csv_rows if r["task"] == "all"]
    return g


BLOCK = "<!-- generated:{key}:{end} -->"  # a generated block in a Markdown file: bench tables refreshes it


def update_blocks(doc: Path, grids: dict[str, Grid], preamble: str) -> bool:
    """Replace each generated block of ``doc`` (between ``BLOCK`` markers naming a grid) with that
    grid's Markdown; False when the file has none."""
    if not doc.is_file():
        return False
    text = orig = doc.read_text()
    for key, grid in grids.items():
        start, end = BLOCK.format(key=key, end="start"), BLOCK.format(key=key, end="end")
        if start not in text or end not in text:
            continue
        head, rest = text.split(start, 1)
        _, tail = rest.split(end, 1)
        body = grid.markdown(preamble).split("\n", 2)[2].strip()  # without the "# title" line
        text = f"{head}{start}\n{body}\n{end}{tail}"
    if text == orig:
        return False
    write_text_atomic(doc, text)
    return True


def tables_dir(results: Path, base_seed: int, kind: str = "tables") -> Path:
    """Where the tables (or figures) of a base seed go: the published seed's in ``results/tables``,
    any other seed's (the tuning seed 0) in ``results/tables/seed<S>``, so they are never mistaken."""
    root = Path(results) / kind
    return root if base_seed == REPORT_BASE_SEED else root / f"seed{base_seed}"


def write_tables(results: Path, base_seed: int, only: list[str] | None = None, revision: str = "",
                 current_env: Callable[[str, str, str], str | None] = current_env_hash,
                 current_method: Callable[[str], str | None] = current_method_hash,
                 docs: tuple[Path, ...] = ()) -> dict:
    """Regenerate every table from ``results``' records; returns a summary of what was written.
    ``docs``: Markdown files (the README, the reproduction report) whose generated blocks are
    refreshed from these tables when the published base seed is written."""
    read = read_all(results)
    cells = group_cells(read.records, base_seed, current_env, current_method)
    seeds = sorted({r.get("base_seed") for r in read.records})
    pre = (f"Generated by `bench tables --seed {base_seed}` (code {revision or '?'}) from {sum(c.n for c in cells.values())} "
           f"records at base seed {base_seed} under {results}/runs/*/episodes.jsonl; each record names its git revision (CSV).")
    if not cells and read.records:
        pre += f" No records at base seed {base_seed}; records exist at base seed(s) {seeds}: `bench tables --seed {seeds[0]}`."
    small = sorted({c.group[3] for c in cells.values()} - {"paper"})
    if small:
        pre += (f" Profile(s) {', '.join(small)}: reduced training budgets and trials — these cells test the pipeline, "
                "they are not comparable with the paper's numbers.")
    flatness = training_flatness(results, cells)
    grids = [paper_grid(t, cells, flatness) for t in TABLES.values()]
    grids += [stages_grid(cells), comparisons_grid(cells), claims_grid(cells), ood_drop_grid(cells), cells_grid(cells),
              headline_grid(cells), claims_summary_grid(cells), *(compact_table_grid(t, cells) for t in TABLES.values())]
    if only:
        grids = [g for g in grids if g.key in only]
    written = []
    for g in grids:
        for ext, text in (("md", g.markdown(pre)), ("tex", g.latex(pre)), ("csv", g.csv())):
            p = tables_dir(results, base_seed) / f"{g.key}.{ext}"
            write_text_atomic(p, text)
            written.append(p)
    from bench.figures import write_figures  # the paper tables', ablations' and per-stage figures

    written += write_figures(cells, tables_dir(results, base_seed, "figures"), [g.key for g in grids])
    if base_seed == REPORT_BASE_SEED:
        written += [d for d in docs if update_blocks(Path(d), {g.key: g for g in grids}, pre)]
    return {"records": len(read.records), "cells": len(cells), "problems": read.problems, "written": written, "seeds": seeds}
