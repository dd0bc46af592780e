"""bench report html: the page of hand-made records, rendered by a real headless browser (Debian's
Chromium), holds every table bench tables wrote, and every file it embeds or links exists beside it."""

import json
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from bench.cli import build_parser, cmd_report_html, main
from bench.evaluator import video_stem
from bench.paper import TABLES
from bench.report_html import ReportHtmlError, parse_table_md, write_report
from bench.tables import write_tables

CHROMIUM = Path("/usr/bin/chromium")


def _rec(method, task, setting, stream, trial, success, n_stages=3, **kw):
    r = {"method": method, "task": task, "setting": setting, "stream": stream, "trial": trial, "seed": 1000 + trial,
         "method_hash": "m1", "env_hash": "e1", "demo_set": "none", "base_seed": 1000, "profile": "paper",
         "success": success, "stage_success": [success] * n_stages, "n_stages": n_stages,
         "average_length": n_stages if success else 0, "steps": 100 + trial, "failure_reason": None if success else "timeout",
         "git_rev": "abc1234", "finished_utc": f"2026-01-01T00:00:{trial:02d}+00:00"}
    r.update(kw)
    return r


def _env(task, setting, stream):
    return "e1"


def _method(method):
    return "m1"


def _results(tmp_path: Path) -> Path:
    res = tmp_path / "results"
    recs = []
    recs += [_rec("sid-closed", "pnp_box", "dynamic", "workspace", i, i < 7) for i in range(10)]  # Table II
    recs += [_rec("dp3", "pnp_box", "dynamic", "id", i, i < 3) for i in range(10)]
    recs += [_rec("sid-open", "pnp_box", "ood", "ood", i, i < 6) for i in range(10)]  # Table I
    recs += [_rec("sid-closed-noaug", "pnp_box", "ood", "ood", i, i < 4) for i in range(10)]  # an ablation
    recs += [_rec("act", "hang_cup", "id", "id", i, i < 9, n_stages=2) for i in range(10)]
    recs += [_rec("sid-closed", "hang_cup", "clutter", "workspace", i, True, n_stages=2) for i in range(10)]  # Table III
    d = res / "runs" / "hand_made"
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    return res


class _Dom(HTMLParser):
    """Tables (id → header cells), references (tag, attribute, value), tags and text of a rendered DOM."""

    def __init__(self):
        super().__init__()
        self.tables: dict[str, list[str]] = {}
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []
        self.text: list[str] = []
        self._table = self._th = None
        self._thead = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "table":
            self._table = a.get("id") or f"anonymous-{len(self.tables)}"
            self.tables[self._table] = []
        elif tag == "thead":
            self._thead = True
        elif tag == "th" and self._thead:
            self._th = []
        for attr in ("src", "href", "poster", "data"):
            if a.get(attr) is not None:
                self.refs.append((tag, attr, a[attr]))

    def handle_endtag(self, tag):
        if tag == "th" and self._th is not None:
            self.tables[self._table].append("".join(self._th).strip())
            self._th = None
        elif tag == "thead":
            self._thead = False
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        self.text.append(data)
        if self._th is not None:
            self._th.append(data)


def _render(page: Path, profile: Path) -> str:
    """The DOM headless Chromium builds from the page (file://, no network)."""
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={profile}", "--dump-dom", page.resolve().as_uri()]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "</html>" in out.stdout, out.stderr[-2000:]
    return out.stdout


@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's Chromium at /usr/bin/chromium "
                                                   "(apt-get install chromium; scripts/setup.sh installs it)")
def test_the_page_renders_every_table_and_links_only_files_that_exist(tmp_path):
    res = _results(tmp_path)
    write_tables(res, 1000, current_env=_env, current_method=_method)
    # bench run --video names: one success (trial 0) and one failure (trial 8) of SID-C pnp_box dynamic@workspace
    vids = res / "videos" / "pnp_box_dynamic"
    vids.mkdir(parents=True)
    ok = vids / f"{video_stem('sid-closed', 'pnp_box', 'dynamic', 'workspace', 0, 1000)}.mp4"
    bad = vids / f"{video_stem('sid-closed', 'pnp_box', 'dynamic', 'workspace', 8, 1008)}.webm"
    ok.write_bytes(b"\x00\x00\x00\x18ftypmp42\x00\x00\x00\x00mp42isom")
    bad.write_bytes(b"\x1aE\xdf\xa3\x9fB\x86\x81\x01")
    out = tmp_path / "site" / "report"
    index, warnings = write_report(res, 1000, out, revision="abc1234", current_env=_env, current_method=_method)
    assert index == out / "index.html" and not warnings
    assert not list(out.parent.glob("*.tmp-*"))  # the temp folder was renamed into place

    dom = _Dom()
    dom.feed(_render(index, tmp_path / "chromium-profile"))
    text = " ".join(dom.text)
    assert "script" not in dom.tags and "iframe" not in dom.tags

    # every table bench tables wrote is in the rendered page, with its header
    md = sorted((res / "tables").glob("*.md"))
    assert {p.stem for p in md} >= {"headline", *TABLES, "stages", "cells", "claims_summary"}
    for p in md:
        t = parse_table_md(p.stem, p.read_text())
        assert f"table-{p.stem}" in dom.tables, p.stem
        assert dom.tables[f"table-{p.stem}"] == t.header, p.stem
    t2 = parse_table_md("table2_dynamic", (res / "tables" / "table2_dynamic.md").read_text())
    assert any("70 [40, 89] n=10" in c for row in t2.rows for c in row) and "70 [40, 89] n=10" in text

    # every embedded or linked file exists relative to the page; nothing comes from a network
    page_dir = index.parent
    files = []
    for tag, attr, value in dom.refs:
        url = urlsplit(value)
        assert not url.scheme and not url.netloc, (tag, attr, value)
        if not url.path:  # an in-page anchor
            assert url.fragment and f'id="{url.fragment}"' in index.read_text(), value
            continue
        target = (page_dir / unquote(url.path)).resolve()
        assert target.is_file(), (tag, attr, value)
        files.append((tag, target))
    imgs = {t.name for tag, t in files if tag == "img"}
    assert imgs == {p.name for p in (res / "figures").glob("*.png")}
    assert {"ablations.png", "stages_pnp_box.png", "stages_hang_cup.png", *(f"{k}.png" for k in TABLES)} <= imgs
    linked = {t.name for tag, t in files if tag == "a"}
    assert {p.name for p in (res / "tables").iterdir() if p.suffix in (".md", ".tex", ".csv")} <= linked
    sources = {t for tag, t in files if tag == "source"}
    assert sources == {ok.resolve(), bad.resolve()}  # the videos are linked where they are, not copied
    assert "no video recorded" in text and "none in 10 episodes" in text  # SID-C hang_cup clutter: 10/10


def test_the_page_is_replaced_whole_and_a_foreign_folder_never(tmp_path):
    res = _results(tmp_path)
    write_tables(res, 1000, current_env=_env, current_method=_method)
    index, _ = write_report(res, 1000, None, current_env=_env, current_method=_method)
    assert index == res / "report" / "index.html"
    (res / "report" / "stale.txt").write_text("from an earlier page")
    write_report(res, 1000, None, current_env=_env, current_method=_method)
    assert not (res / "report" / "stale.txt").exists() and (res / "report" / "tables" / "headline.md").is_file()
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep")
    with pytest.raises(ReportHtmlError, match="not a page"):
        write_report(res, 1000, foreign, current_env=_env, current_method=_method)
    assert [p.name for p in foreign.iterdir()] == ["mine.txt"]
    # tables older than the records: the page says so
    with open(res / "runs" / "hand_made" / "episodes.jsonl", "a") as f:
        f.write(json.dumps(_rec("dp3", "pnp_box", "dynamic", "id", 10, True)) + "\n")
    _, warnings = write_report(res, 1000, None, current_env=_env, current_method=_method)
    assert any("bench tables --seed 1000" in w for w in warnings)
    assert "bench tables --seed 1000" in (res / "report" / "index.html").read_text()


def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    empty = tmp_path / "empty"
    (empty / "runs").mkdir(parents=True)
    assert main(["report", "html", "--results", str(empty)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no records" in err[0]
    assert sorted(p.name for p in empty.iterdir()) == ["runs"]
    res = _results(tmp_path)  # records, but no tables yet
    with pytest.raises(ReportHtmlError, match="no tables"):
        write_report(res, 1000, None, current_env=_env, current_method=_method)
    with pytest.raises(ReportHtmlError, match="no records at base seed 0"):
        write_report(res, 0, None, current_env=_env, current_method=_method)
    assert sorted(p.name for p in res.iterdir()) == ["runs"]
    args = build_parser().parse_args(["report", "html", "--results", str(res), "--seed", "7", "--out", str(tmp_path / "o")])
    assert args.func is cmd_report_html and (args.seed, args.out) == (7, str(tmp_path / "o"))

