"""``bench report html``: the results on one static page, ``<results>/report/index.html``.

    bench report html [--results DIR] [--seed 1000] [--out DIR]

The page shows what ``bench tables`` wrote (it never recomputes a table): the headline table,
Tables I–III, the claims, the ID → OOD drop and the per-stage table rendered from their Markdown
under ``<results>/tables/``, with links to each table's ``.md``, ``.tex`` and ``.csv``; every figure
of ``<results>/figures/`` (the paper tables', ``ablations.png``, ``stages_<task>.png``); and, per main
cell (a cell of Tables I–III of one of the paper's methods), one success and one failure video where
``bench run --video <results>/videos`` recorded them. Tables and figures are copied next to the page
(``tables/``, ``figures/``), so the folder is a snapshot that opens anywhere; videos, which are large,
are linked by their path relative to the page. Inline CSS, no script, nothing fetched from a network.

Videos are matched to the cell's records by ``bench run``'s file name
(``bench.evaluator.video_stem``: ``<method>_<task>_<setting>@<stream>_<trial:03d>_seed<episode seed>``,
``.mp4`` or ``.webm``) anywhere under ``<results>/videos/``; the episode seed keeps the videos of
different base seeds apart (the newest file wins when a name occurs twice).

The page is built in a temp folder beside ``--out`` and renamed into place; an existing ``--out``
is replaced only when it holds an earlier page. Bad input (no records at the base seed, no tables)
raises :class:`ReportHtmlError` before anything is written.
"""

from __future__ import annotations

import html
import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from bench.evaluator import video_stem
from bench.paper import PAPER_LABEL, TABLES, paper_stream
from bench.records import read_all
from bench.seeding import REPORT_BASE_SEED
from bench.tables import current_env_hash, current_method_hash, group_cells, tables_dir

GENERATOR = "bench report html"
MAIN_TABLES = ("headline", "table1_static", "table2_dynamic", "table3_clutter")
SUMMARY_TABLES = ("claims_summary", "ood_drop")
VIDEO_SUFFIXES = (".mp4", ".webm")
VIDEO_TYPES = {".mp4": "video/mp4", ".webm": "video/webm"}
TABLE_EXTS = (".md", ".tex", ".csv")


class ReportHtmlError(Exception):
    """Bad input: one line, nothing written."""


# ---------------------------------------------------------------------------------------------- markdown
@dataclass
class MdTable:
    """One ``bench tables`` Markdown file: title, preamble, the pipe table, and the notes."""

    key: str
    title: str
    preamble: str
    header: list[str]
    rows: list[list[str]]
    notes: list[str]


def _split_row(line: str) -> list[str]:
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") else inner
    return [c.strip() for c in inner.split(" | ")]


def parse_table_md(key: str, text: str) -> MdTable:
    """Parse the Markdown ``bench.tables.Grid.markdown`` writes (a title, a paragraph, a pipe table,
    "- " notes); lines of any other kind go into the notes, so nothing is dropped."""
    title, pre, header, rows, notes = key, [], [], [], []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("# ") and title == key and not header:
            title = line[2:].strip()
        elif line.startswith("|") and not header:
            header = _split_row(line)
            if i + 1 < len(lines) and set(lines[i + 1].replace("|", "").strip()) <= set("-: "):
                i += 1  # the separator row
        elif line.startswith("|"):
            rows.append(_split_row(line))
        elif line.startswith("- "):
            notes.append(line[2:].strip())
        elif line.strip():
            (notes if header else pre).append(line.strip())
        i += 1
    return MdTable(key, title, " ".join(pre), header, rows, notes)


_CODE = re.compile(r"`([^`]+)`")


def inline(text: str) -> str:
    """Escaped text with Markdown's `code` spans as <code>."""
    return _CODE.sub(lambda m: f"<code>{m.group(1)}</code>", html.escape(text, quote=False))


def table_html(t: MdTable, preamble_shown: str = "") -> str:
    head = "".join(f"<th>{inline(h)}</th>" for h in t.header)
    body = "\n".join("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>" for r in t.rows)
    out = [f'<table id="table-{html.escape(t.key)}" class="results"><thead><tr>{head}</tr></thead><tbody>', body,
           "</tbody></table>"]
    if not t.rows:
        out.append('<p class="none">no rows</p>')
    if t.preamble and t.preamble != preamble_shown:
        out.insert(0, f'<p class="preamble">{inline(t.preamble)}</p>')
    if t.notes:
        out.append('<ul class="notes">' + "".join(f"<li>{inline(n)}</li>" for n in t.notes) + "</ul>")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------- videos
def find_videos(videos_dir: Path) -> dict[str, Path]:
    """Video stem → file, anywhere under ``videos_dir`` (the newest when a stem occurs twice)."""
    found: dict[str, Path] = {}
    if not videos_dir.is_dir():
        return found
    for p in sorted(videos_dir.rglob("*")):
        if p.suffix.lower() in VIDEO_SUFFIXES and p.is_file() and ".tmp-" not in p.name:
            if p.stem not in found or p.stat().st_mtime > found[p.stem].stat().st_mtime:
                found[p.stem] = p
    return found


@dataclass
class Episode:
    record: dict
    video: Path


def pick_videos(cell, videos: dict[str, Path]) -> tuple[Episode | None, Episode | None]:
    """The first success and the first failure (in trial order) of the cell's records that have a video."""
    picked: dict[bool, Episode] = {}
    for r in sorted(cell.records, key=lambda r: r["trial"]):
        ok = bool(r["success"])
        v = videos.get(video_stem(cell.method, cell.task, cell.setting, cell.stream, r["trial"], r["seed"]))
        if ok not in picked and v is not None:
            picked[ok] = Episode(r, v)
    return picked.get(True), picked.get(False)


# ---------------------------------------------------------------------------------------------- page
CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1d1d1f;background:#fafafa}
header,main{max-width:1500px;margin:0 auto;padding:0 24px}
header{padding-top:18px}
h1{font-size:24px;margin:8px 0}
h2{font-size:19px;margin:34px 0 8px;border-bottom:2px solid #ddd;padding-bottom:4px}
h3{font-size:15px;margin:18px 0 6px}
nav a{margin-right:14px}
a{color:#0b57d0}
.meta,.preamble,.notes,.files,.none{color:#555;font-size:12px}
.warn{background:#fff4ce;border:1px solid #e0c36a;padding:6px 10px;border-radius:4px}
.scroll{overflow-x:auto}
table.results,table.videos{border-collapse:collapse;font-size:12px;background:#fff;margin:6px 0}
table.results th,table.results td,table.videos th,table.videos td{border:1px solid #ddd;padding:3px 6px;text-align:left;
vertical-align:top}
table.results th,table.videos th{background:#f0f0f0;position:sticky;top:0}
table.results tbody tr:nth-child(even){background:#f7f7f9}
table.results td{white-space:nowrap}table.results td:first-child{font-weight:600}
img.fig{max-width:100%;border:1px solid #ddd;background:#fff;margin:6px 0}
figure{margin:0 0 6px}
figcaption{font-size:11px;color:#444}
video{width:220px;background:#000;display:block}
.ok{color:#18794e;font-weight:600}.fail{color:#b3261e;font-weight:600}
details{margin:8px 0}summary{cursor:pointer;font-weight:600}
code{font-size:11px;background:#eee;padding:0 3px;border-radius:3px}
""".strip()


def _href(path: Path | str) -> str:
    return html.escape(quote(Path(path).as_posix(), safe="/@._-"))


def _files_links(key: str, present: set[str]) -> str:
    links = [f'<a href="{_href(f"tables/{key}{ext}")}">{key}{ext}</a>' for ext in TABLE_EXTS if f"{key}{ext}" in present]
    return f'<p class="files">files: {" · ".join(links)}</p>' if links else ""


def _img(name: str, alt: str) -> str:
    return f'<img class="fig" src="{_href(f"figures/{name}")}" alt="{html.escape(alt)}" loading="lazy">'


def _no_video(ok: bool, cell) -> str:
    what, cls = ("success", "ok") if ok else ("failure", "fail")
    none = cell.k == 0 if ok else cell.k == cell.n
    return f'<span class="{cls}">{what}</span>: ' + (f"none in {cell.n} episodes" if none else "no video recorded")


def _episode_html(ep: Episode | None, ok: bool, cell, page_dir: Path) -> str:
    what = "success" if ok else "failure"
    cls = "ok" if ok else "fail"
    if ep is None:
        return f'<p class="none">{_no_video(ok, cell)}</p>'
    rel = os.path.relpath(ep.video.resolve(), page_dir.resolve())
    r = ep.record
    why = "" if ok else f" · {html.escape(str(r.get('failure_reason') or '').split(':')[0])}"
    typ = VIDEO_TYPES.get(ep.video.suffix.lower(), "video/mp4")
    return (f'<figure><video controls muted preload="none"><source src="{_href(rel)}" type="{typ}"></video>'
            f'<figcaption><span class="{cls}">{what}</span> · trial {r["trial"]} · {r.get("steps", "?")} steps{why} · '
            f'<a href="{_href(rel)}">{html.escape(ep.video.name)}</a></figcaption></figure>')


def videos_html(cells: dict, videos: dict[str, Path], page_dir: Path) -> tuple[str, int, int]:
    """Per paper table: rows = its (task, setting) columns, columns = the paper's methods with records
    in it; each main cell shows up to one success and one failure video. Returns (html, cells with a
    video, main cells with records)."""
    out, with_video, total = [], 0, 0
    for table in TABLES.values():
        methods = [m for m in table.numbers
                   if any((c := cells.get((m, t, s, paper_stream(m, s)))) is not None and c.n for t, s in table.columns)]
        missing = [PAPER_LABEL.get(m, m) for m in table.numbers if m not in methods]
        out.append(f"<h3>{html.escape(table.title)}</h3>")
        if not methods:
            out.append('<p class="none">no records of the paper\'s methods in this table</p>')
            continue
        head = "<th>cell</th>" + "".join(f"<th>{html.escape(PAPER_LABEL.get(m, m))} "
                                         f"<span class=\"none\">@{'/'.join(sorted({paper_stream(m, s) for s in table.settings}))}"
                                         f"</span></th>" for m in methods)
        rows = []
        for t, s in table.columns:
            tds = []
            for m in methods:
                c = cells.get((m, t, s, paper_stream(m, s)))
                if c is None or not c.n:
                    tds.append('<td><p class="none">no records</p></td>')
                    continue
                total += 1
                good, bad = pick_videos(c, videos)
                with_video += good is not None or bad is not None
                if good is None and bad is None:  # one line
                    tds.append(f'<td><p class="none">{c.k}/{c.n} successes · {_no_video(True, c)} · {_no_video(False, c)}'
                               "</p></td>")
                else:
                    tds.append(f'<td><p class="meta">{c.k}/{c.n} successes</p>{_episode_html(good, True, c, page_dir)}'
                               f"{_episode_html(bad, False, c, page_dir)}</td>")
            rows.append(f"<tr><th>{html.escape(t)} {html.escape(s)}</th>{''.join(tds)}</tr>")
        out.append(f'<div class="scroll"><table class="videos" id="videos-{table.key}"><thead><tr>{head}</tr></thead>'
                   f"<tbody>{''.join(rows)}</tbody></table></div>")
        if missing:
            out.append(f'<p class="none">no records: {html.escape(", ".join(missing))}</p>')
    return "\n".join(out), with_video, total


def _section(sid: str, title: str, body: str) -> str:
    return f'<section id="{sid}"><h2>{html.escape(title)}</h2>\n{body}\n</section>'


def build_page(results: Path, base_seed: int, page_dir: Path, tables: dict[str, MdTable], table_files: set[str],
               figures: list[str], cells: dict, videos: dict[str, Path], revision: str, warnings: list[str]) -> str:
    first = tables.get("headline") or next(iter(tables.values()))
    pre = first.preamble
    fig_set = set(figures)
    shown_figs: set[str] = set()
    nav, body = [], []

    def add(sid: str, title: str, html_body: str) -> None:
        nav.append(f'<a href="#{sid}">{html.escape(title)}</a>')
        body.append(_section(sid, title, html_body))

    def table_block(key: str, heading: bool = True) -> str:
        t = tables[key]
        parts = [f"<h3>{inline(t.title)}</h3>"] if heading else []
        parts += [f'<div class="scroll">{table_html(t, pre)}</div>', _files_links(key, table_files)]
        return "\n".join(parts)

    def fig(name: str, alt: str) -> str:
        if name not in fig_set:
            return f'<p class="none">figure {html.escape(name)} not found under the figures folder (run `bench tables`)</p>'
        shown_figs.add(name)
        return _img(name, alt)

    if "headline" in tables:
        add("headline", "Headline", table_block("headline", heading=False))
    for key in MAIN_TABLES[1:]:
        if key not in tables:
            continue
        parts = [fig(f"{key}.png", tables[key].title)]
        compact = f"{key}_compact"
        if compact in tables:  # ours / paper at a glance, then the full cells (intervals, n, footnotes)
            parts.append(table_block(compact))
            parts.append(f'<details id="full-{key}"><summary>{inline(tables[key].title)}: success % with the 95 % Wilson '
                         f"interval, n and the footnotes</summary>\n{table_block(key, heading=False)}\n</details>")
        else:
            parts.append(table_block(key))
        add(key, tables[key].title, "\n".join(parts))
    add("ablations", "Ablations and other methods",
        '<p class="meta">The SID ablations and the other methods that are not the paper\'s, beside SID-C and SID-O '
        "on the cells where they have records (their numbers: the cells table below).</p>\n"
        + fig("ablations.png", "ablations"))
    stage_figs = sorted(f for f in figures if f.startswith("stages_") and f.endswith(".png"))
    shown_figs.update(stage_figs)
    stage_body = "\n".join(_img(f, f[:-4]) for f in stage_figs) or '<p class="none">no per-stage figures</p>'
    if "stages" in tables:  # long (every cell of a multi-stage task): folded under the figures
        stage_body += (f'\n<details id="full-stages"><summary>{inline(tables["stages"].title)}</summary>\n'
                       f"{table_block('stages', heading=False)}\n</details>")
    add("stages", "Per-stage success", stage_body)
    summary = "\n".join(table_block(k) for k in SUMMARY_TABLES if k in tables)
    if summary:
        add("claims", "Claims and ID → OOD drop", summary)
    vids, n_vid, n_main = videos_html(cells, videos, page_dir)
    add("videos", "Videos", f'<p class="meta">{n_vid} of {n_main} main cells with records have a video under '
                            f"<code>{html.escape(str(results / 'videos'))}</code> (<code>bench run --video DIR</code> names "
                            "them <code>method_task_setting@stream_trial.mp4</code>; the name carries no base seed, so that "
                            "folder should hold only this seed's runs). Per cell: the first success and the first failure "
                            "in trial order that have a video.</p>\n" + vids)
    shown_keys = set(MAIN_TABLES) | set(SUMMARY_TABLES) | {"stages"} | {f"{k}_compact" for k in MAIN_TABLES}
    more = [k for k in tables if k not in shown_keys]
    if more:
        add("more", "More tables", "\n".join(
            f"<details id=\"more-{html.escape(k)}\"><summary>{inline(tables[k].title)}</summary>\n{table_block(k, heading=False)}"
            "\n</details>" for k in more))
    other_figs = [f for f in figures if f not in shown_figs]
    links = "".join(f'<li><a href="{_href(f"tables/{f}")}">tables/{html.escape(f)}</a></li>' for f in sorted(table_files))
    links += "".join(f'<li><a href="{_href(f"figures/{f}")}">figures/{html.escape(f)}</a></li>' for f in figures)
    add("files", "Files", "\n".join(_img(f, f) for f in other_figs) + f'<ul class="files">{links}</ul>')

    warn = "".join(f'<p class="warn">{inline(w)}</p>' for w in warnings)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">\n<meta name="generator" content="{GENERATOR}">\n'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>SID benchmark results, base seed {base_seed}</title>\n<style>\n{CSS}\n</style></head>\n<body>\n"
            f"<header><h1>SID benchmark: results at base seed {base_seed}</h1>\n"
            f'<p class="meta">Page: <code>bench report html --seed {base_seed}</code> (code {html.escape(revision or "?")}) '
            f"from <code>{html.escape(str(results))}</code>. Tables: {inline(pre)}</p>\n{warn}\n"
            f"<nav>{''.join(nav)}</nav></header>\n<main>\n" + "\n".join(body) + "\n</main>\n</body></html>\n")


# ---------------------------------------------------------------------------------------------- writing
_PREAMBLE_N = re.compile(r"from (\d+) records at base seed (-?\d+)")


def _is_report(path: Path) -> bool:
    index = path / "index.html"
    try:
        return index.is_file() and f'content="{GENERATOR}"' in index.read_text(errors="replace")[:2000]
    except OSError:
        return False


def write_report(results: Path, base_seed: int = REPORT_BASE_SEED, out: Path | None = None, revision: str = "",
                 current_env: Callable[[str, str, str], str | None] = current_env_hash,
                 current_method: Callable[[str], str | None] = current_method_hash) -> tuple[Path, list[str]]:
    """Write the page; returns (its index.html, warnings). Raises :class:`ReportHtmlError` on bad input."""
    results = Path(results)
    read = read_all(results)
    if not read.records:
        raise ReportHtmlError(f"no records under {results}/runs (run `bench run` first, or pass --results DIR)")
    cells = group_cells(read.records, base_seed, current_env, current_method)
    if not cells:
        seeds = sorted({r.get("base_seed") for r in read.records}, key=str)
        raise ReportHtmlError(f"no records at base seed {base_seed} under {results}/runs (records at base seeds {seeds})")
    tdir, fdir = tables_dir(results, base_seed), tables_dir(results, base_seed, "figures")
    md = sorted(tdir.glob("*.md")) if tdir.is_dir() else []
    if not md:
        raise ReportHtmlError(f"no tables under {tdir} (run `bench tables --seed {base_seed}` first)")
    out = Path(out) if out is not None else tables_dir(results, base_seed, "report")
    if out.exists() and not _is_report(out) and (not out.is_dir() or any(out.iterdir())):
        raise ReportHtmlError(f"--out {out} exists and is not a page of `bench report html`: not replacing it")
    if out.resolve() in (results.resolve(), *results.resolve().parents):
        raise ReportHtmlError(f"--out {out} would replace the results directory")

    parsed = {p.stem: parse_table_md(p.stem, p.read_text()) for p in md}
    order = [k for k in (*MAIN_TABLES, *SUMMARY_TABLES, "stages") if k in parsed] + sorted(set(parsed) - set(MAIN_TABLES)
                                                                                           - set(SUMMARY_TABLES) - {"stages"})
    tables = {k: parsed[k] for k in order}
    table_files = sorted(p for p in tdir.iterdir() if p.is_file() and p.suffix in TABLE_EXTS and ".tmp-" not in p.name)
    figures = sorted(p for p in fdir.glob("*.png") if ".tmp-" not in p.name) if fdir.is_dir() else []

    warnings = []
    n_now = sum(c.n for c in cells.values())
    m = _PREAMBLE_N.search(next(iter(tables.values())).preamble)
    if m and int(m.group(1)) != n_now:
        warnings.append(f"the tables were made from {m.group(1)} records at base seed {base_seed}; there are {n_now} now: "
                        f"run `bench tables --seed {base_seed}` to refresh them (the videos are matched to the records now)")
    warnings += [f"records: {p}" for p in read.problems]

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f"{out.name}.tmp-{os.getpid()}"
    old = out.parent / f"{out.name}.old.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / "tables").mkdir(parents=True)
        (tmp / "figures").mkdir()
        for p in table_files:
            shutil.copy2(p, tmp / "tables" / p.name)
        for p in figures:
            shutil.copy2(p, tmp / "figures" / p.name)
        page = build_page(results, base_seed, out, tables, {p.name for p in table_files}, [p.name for p in figures], cells,
                          find_videos(results / "videos"), revision, warnings)
        (tmp / "index.html").write_text(page, encoding="utf-8")
        if out.exists():
            out.rename(old)
        try:
            tmp.rename(out)
        except OSError:
            if old.exists():
                old.rename(out)  # the earlier page stays
            raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return out / "index.html", warnings
