"""The figures of ``bench tables`` (PNG, matplotlib's Agg backend, each written atomically), drawn from
the same cells as the tables (``bench.tables.group_cells``), under ``<results>/figures/``:

- ``table1_static.png``, ``table2_dynamic.png``, ``table3_clutter.png``: one bar per method and
  (task, setting) column, our success rate with its 95 % Wilson interval, and a tick at the paper's
  number. Only the paper's methods (and the privileged expert, the tables' reference row); no
  ablation or plugin method.
- ``ablations.png``: every other method with records (the SID ablations, ``act-te``, plugins) beside
  SID-C and SID-O (and the method it varies, e.g. ACT for ``act-te``) on each cell where it has records.
- ``stages_<task>.png``: per multi-stage task, the share of episodes through each stage (in order),
  one panel per setting@stream, the paper's methods and the expert.

One method has one colour in every figure (:data:`COLOURS`; :func:`colour` gives a name outside it a
colour of its own from a palette none of those use, the same in every run). This module reads cells
by their public attributes only (``method``, ``task``, ``setting``, ``stream``, ``n``, ``k``,
``rate``, ``records``, ``frame``), so it never imports ``bench.tables``, which calls it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from bench.atomic import atomic_path
from bench.paper import METHODS, TABLES, PaperTable, method_label, paper_stream
from bench.stats import wilson

COLOURS: dict[str, str] = {
    # the paper's methods and the reference
    "expert": "#333333",
    "sid-closed": "#d62728",
    "sid-open": "#ff7f0e",
    "act": "#1f77b4",
    "dp3": "#2ca02c",
    "mt3": "#9467bd",
    "ret-bc": "#8c564b",
    "pi0.5": "#e377c2",
    # variants and ablations
    "act-te": "#aec7e8",
    "sid-closed-icp": "#ff9896",
    "sid-closed-noaug": "#bcbd22",
    "sid-open-noaug": "#ffbb78",
    "sid-closed-nofield": "#17becf",
    "sid-closed-noprogress": "#c5b0d5",
    "expert-noreplan": "#7f7f7f",
    "expert-replay-nominal": "#c7c7c7",
}
FALLBACK_PALETTE: tuple[str, ...] = (  # for names outside COLOURS; none of these is in COLOURS
    "#98df8a", "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5", "#1b9e77", "#7570b3", "#e7298a", "#66a61e",
    "#e6ab02", "#a6761d", "#00429d", "#93003a", "#4a6c2f")
assert not set(FALLBACK_PALETTE) & set(COLOURS.values())

MAIN_METHODS = ("expert", *METHODS)
"""The methods of the paper-table and per-stage figures, in the tables' order: the expert and the paper's."""
VARIANT_OF = {"sid-closed-icp": "sid-closed", "sid-closed-noaug": "sid-closed", "sid-open-noaug": "sid-open",
              "sid-closed-nofield": "sid-closed", "sid-closed-noprogress": "sid-closed", "act-te": "act",
              "expert-noreplan": "expert", "expert-replay-nominal": "expert"}
"""A variant → the method it varies (its reference bar in ``ablations.png``, beside SID-C and SID-O)."""
ABLATIONS = tuple(m for m, base in VARIANT_OF.items() if base.startswith("sid-"))
SETTING_ORDER = ("id", "ood", "dynamic", "clutter")
STREAM_ORDER = ("id", "ood", "workspace")


def colour(method: str) -> str:
    """The method's colour: fixed for the registered methods, else one of :data:`FALLBACK_PALETTE`
    picked by a hash of the name (stable across runs and processes)."""
    if method in COLOURS:
        return COLOURS[method]
    h = int.from_bytes(hashlib.sha256(method.encode()).digest()[:8], "big")
    return FALLBACK_PALETTE[h % len(FALLBACK_PALETTE)]


def label(method: str, cells: Mapping | None = None) -> str:
    """The method's legend entry: its paper label and the perception its records declare."""
    seen = {str(c.records[0].get("perception")) for k, c in (cells or {}).items() if k[0] == method and c.n}
    return method_label(method, seen)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=120)
    _plt().close(fig)
    return path


def _rate_err(k: int, n: int) -> tuple[float, float, float]:
    """(rate %, lower error, upper error) in points, Wilson 95 %; NaN rate for n = 0."""
    if not n:
        return float("nan"), 0.0, 0.0
    lo, hi = wilson(k, n)
    r = k / n
    return 100 * r, max(0.0, 100 * (r - lo)), max(0.0, 100 * (hi - r))


def _cell(cells: Mapping, method: str, task: str, setting: str, stream: str | None = None):
    c = cells.get((method, task, setting, stream or paper_stream(method, setting)))
    return c if c is not None and c.n else None


def paper_methods(table: PaperTable, cells: Mapping) -> list[str]:
    """The methods a paper-table figure shows, in the tables' order: the expert where it has records,
    then the paper's methods (with or without records: the paper's ticks)."""
    has = {m for m in ("expert",) if any(_cell(cells, m, t, s) for t, s in table.columns)}
    return [m for m in ("expert", *table.numbers) if m in has or m in table.numbers]


def paper_figure(table: PaperTable, cells: Mapping, path: Path) -> Path:
    """Bars: ours ± 95 % Wilson per method and column; ticks: the paper's number (no ablations)."""
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    methods = paper_methods(table, cells)
    x = np.arange(len(table.columns))
    w = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(table.columns)) + 1.2, 3.8))
    for i, m in enumerate(methods):
        off = x - 0.4 + w * (i + 0.5)
        vals = [_rate_err(c.k, c.n) if (c := _cell(cells, m, t, s)) else (np.nan, 0.0, 0.0) for t, s in table.columns]
        ys = [v[0] for v in vals]
        err = np.array([[v[1] for v in vals], [v[2] for v in vals]])
        ax.bar(off, ys, w, yerr=err, capsize=2, color=colour(m), error_kw={"elinewidth": 0.8}, label=label(m, cells),
               gid=f"bar:{m}")
        paper = [table.numbers.get(m, {}).get(col) for col in table.columns]
        px = [o for o, p in zip(off, paper, strict=True) if p is not None]
        py = [p for p in paper if p is not None]
        if py:
            ax.scatter(px, py, marker="_", s=140, color=colour(m), linewidths=2.5, zorder=3, gid=f"tick:{m}")
            ax.scatter(px, py, marker="_", s=160, color="k", linewidths=0.6, zorder=4)
    ax.set_xticks(x, [f"{t}\n{s}" for t, s in table.columns], fontsize=7)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 105)
    ax.set_title(f"{table.title} (bars: ours ± 95 % Wilson; ticks: the paper's number; no bar: no records)", fontsize=8)
    handles = [Patch(color=colour(m), label=label(m, cells)) for m in methods]
    handles.append(Line2D([], [], color="k", marker="_", linestyle="", markersize=10, label="paper"))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def _cell_key(task: str, setting: str, stream: str) -> tuple:
    return (SETTING_ORDER.index(setting) if setting in SETTING_ORDER else len(SETTING_ORDER), setting, task,
            STREAM_ORDER.index(stream) if stream in STREAM_ORDER else len(STREAM_ORDER), stream)


def ablation_methods(cells: Mapping) -> list[str]:
    """Methods with records that the paper-table figures leave out (ablations, variants, plugins)."""
    others = {m for (m, *_), c in cells.items() if c.n and m not in MAIN_METHODS}
    known = [m for m in COLOURS if m in others]
    return known + sorted(others - set(known))


def ablation_groups(cells: Mapping) -> list[tuple[tuple[str, str, str], list[str]]]:
    """((task, setting, stream), methods) for each cell where a non-paper method has records: the
    references (SID-C, SID-O, the method it varies) with records there, then the variants."""
    variants = ablation_methods(cells)
    streams = sorted({(t, s, st) for (m, t, s, st), c in cells.items() if c.n and m in variants}, key=lambda k: _cell_key(*k))
    out = []
    for t, s, st in streams:
        here = [m for m in variants if _cell(cells, m, t, s, st)]
        refs = list(dict.fromkeys(["sid-closed", "sid-open", *(VARIANT_OF[m] for m in here if m in VARIANT_OF)]))
        refs = [m for m in refs if _cell(cells, m, t, s, st)]
        out.append(((t, s, st), refs + here))
    return out


def ablation_figure(cells: Mapping, path: Path) -> Path:
    """The variants beside SID-C / SID-O on each cell where they have records (ticks: the paper's
    number of a reference method on a paper-table cell)."""
    plt = _plt()
    from matplotlib.patches import Patch

    groups = ablation_groups(cells)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.35 * sum(len(ms) + 1 for _, ms in groups) + 1.5) + 1.5, 3.8))
    x0, centres, shown = 0.0, [], []
    for (t, s, st), ms in groups:
        for j, m in enumerate(ms):
            c = _cell(cells, m, t, s, st)
            y, lo, hi = _rate_err(c.k, c.n)
            ax.bar(x0 + j, y, 0.85, yerr=[[lo], [hi]], capsize=2, color=colour(m), error_kw={"elinewidth": 0.8},
                   gid=f"bar:{m}")
            ax.text(x0 + j, 1, f"{y:.0f}", ha="center", va="bottom", fontsize=6)
            paper = next((tb.numbers.get(m, {}).get((t, s)) for tb in TABLES.values()
                          if (t, s) in tb.columns and paper_stream(m, s) == st), None)
            if paper is not None:
                ax.scatter([x0 + j], [paper], marker="_", s=140, color="k", linewidths=1.5, zorder=3)
            shown.append(m)
        centres.append((x0 + (len(ms) - 1) / 2, f"{t}\n{s}@{st}"))
        x0 += len(ms) + 1
    if groups:
        ax.set_xticks([c for c, _ in centres], [lab for _, lab in centres], fontsize=7)
    else:
        ax.set_xticks([])
        ax.text(0.5, 0.5, "no records of an ablation or other method", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 105)
    ax.set_title("Ablations and other methods beside SID-C / SID-O on the same cells "
                 "(bars: ours ± 95 % Wilson; ticks: the paper's number)", fontsize=8)
    ms = list(dict.fromkeys(shown))
    if ms:
        ax.legend(handles=[Patch(color=colour(m), label=label(m, cells)) for m in ms], fontsize=7, loc="upper left",
                  bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def stage_names(task: str, k: int) -> list[str]:
    """The task's stages as ``object/task key`` (``stage j`` for a task the code does not know)."""
    try:
        import tasks

        names = [f"{x.object_key}/{x.task_key}" for x in tasks.get_task(task).env_cls.stages]
    except (KeyError, ImportError):
        names = []
    return names if len(names) == k else [f"stage {j + 1}" for j in range(k)]


def stage_tasks(cells: Mapping) -> list[str]:
    """Tasks with a multi-stage cell of a main method."""
    return sorted({t for (m, t, _, _), c in cells.items() if c.n and m in MAIN_METHODS and c.records[0]["n_stages"] >= 2})


def stage_figure(task: str, cells: Mapping, path: Path) -> Path:
    """Per setting@stream panel: share of episodes through each stage in order (± 95 % Wilson), per method."""
    plt = _plt()
    from matplotlib.patches import Patch

    mine = {(m, s, st): c for (m, t, s, st), c in cells.items() if t == task and c.n and m in MAIN_METHODS}
    panels = sorted({(s, st) for _, s, st in mine}, key=lambda k: _cell_key(task, *k))
    k = max(c.records[0]["n_stages"] for c in mine.values())
    names = stage_names(task, k)
    ncols = 2 if len(panels) in (2, 4) else min(3, len(panels))
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(max(4.2, 0.9 * k) * ncols, 2.8 * nrows + 0.6), squeeze=False, sharey=True,
                             layout="constrained")
    used = []
    for ax, (s, st) in zip(axes.flat, panels, strict=False):
        ms = [m for m in MAIN_METHODS if (m, s, st) in mine]
        w = 0.8 / len(ms)
        for i, m in enumerate(ms):
            c = mine[(m, s, st)]
            per = np.stack(c.frame["stage_success"].to_list()).astype(bool)
            vals = [_rate_err(int(per[:, j].sum()), c.n) for j in range(min(k, per.shape[1]))]
            xs = np.arange(len(vals)) - 0.4 + w * (i + 0.5)
            ax.bar(xs, [v[0] for v in vals], w, yerr=[[v[1] for v in vals], [v[2] for v in vals]], capsize=1.5,
                   color=colour(m), error_kw={"elinewidth": 0.6}, gid=f"bar:{m}")
            used.append(m)
        ax.set_xticks(np.arange(k), [f"{j + 1}. {n.replace('/', chr(10))}" for j, n in enumerate(names)], fontsize=6.5)
        ax.set_title(f"{s}@{st}", fontsize=8)
        ax.set_ylim(0, 105)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("% through stage (in order)", fontsize=7)
    ms = [m for m in MAIN_METHODS if m in used]
    fig.legend(handles=[Patch(color=colour(m), label=label(m, cells)) for m in ms], fontsize=7, ncol=len(ms),
               loc="outside lower center", frameon=False)
    fig.suptitle(f"{task}: share of episodes through each stage, in order (bars ± 95 % Wilson)", fontsize=9)
    return _save(fig, path)


def write_figures(cells: Mapping, out_dir: Path, keys: Iterable[str] | None = None) -> list[Path]:
    """Every figure of the grids named in ``keys`` (``bench.tables`` grid keys; None: all) into
    ``out_dir``: a paper table's figure for its key, ``ablations.png`` with any paper table,
    ``stages_<task>.png`` with ``stages``. Returns the files written."""
    keys = set(TABLES) | {"stages"} if keys is None else set(keys)
    out_dir = Path(out_dir)
    written = [paper_figure(t, cells, out_dir / f"{k}.png") for k, t in TABLES.items() if k in keys]
    if keys & set(TABLES):
        written.append(ablation_figure(cells, out_dir / "ablations.png"))
    if "stages" in keys:
        written += [stage_figure(t, cells, out_dir / f"stages_{t}.png") for t in stage_tasks(cells)]
    return written
