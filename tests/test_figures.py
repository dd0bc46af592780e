"""bench.figures: one colour per method in every figure, a stable colour for a name it does not know,
no ablation in the paper-table figures, and the files bench tables writes."""

import json
import os
import subprocess
import sys

import pytest
from matplotlib.colors import to_hex

from bench import figures
from bench.paper import TABLES
from bench.tables import group_cells, write_tables

REGISTERED = ("expert", "sid-closed", "sid-open", "act", "act-te", "dp3", "mt3", "ret-bc", "sid-closed-icp",
              "sid-closed-noaug", "sid-open-noaug", "sid-closed-nofield", "sid-closed-noprogress")


def _rec(method, task, setting, stream, trial, success, n_stages=3, **kw):
    r = {"method": method, "task": task, "setting": setting, "stream": stream, "trial": trial, "seed": 1000 + trial,
         "method_hash": "m1", "env_hash": "e1", "demo_set": "none", "base_seed": 1000, "profile": "paper",
         "success": success, "stage_success": [success] * n_stages, "n_stages": n_stages,
         "average_length": n_stages if success else 0, "steps": 100, "failure_reason": None if success else "timeout",
         "git_rev": "abc1234", "finished_utc": f"2026-01-01T00:00:{trial:02d}+00:00"}
    r.update(kw)
    return r


def _records():
    recs = []
    for m, k in (("sid-closed", 9), ("sid-open", 7), ("sid-closed-noaug", 4), ("sid-closed-icp", 5), ("my-plugin", 3)):
        recs += [_rec(m, "pnp_box", "ood", "ood", i, i < k) for i in range(10)]  # Table I, with ablations beside
    recs += [_rec("act", "pnp_box", "id", "id", i, i < 6) for i in range(10)]
    recs += [_rec("dp3", "pnp_box", "ood", "ood", i, i < 2) for i in range(10)]
    recs += [_rec("sid-closed", "pnp_box", "dynamic", "workspace", i, i < 8) for i in range(10)]  # Table II
    recs += [_rec("dp3", "pnp_box", "dynamic", "id", i, i < 3) for i in range(10)]
    return recs


def _cells():
    return group_cells(_records(), 1000, lambda t, s, st: "e1", lambda m: "m1")


@pytest.fixture
def captured(monkeypatch):
    """The figures drawn, by file name, instead of written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: out.setdefault(path.name, fig) and path)
    yield out
    for fig in out.values():
        plt.close(fig)


def _bar_colours(fig) -> dict[str, set[str]]:
    """method → the colours of its bars (the patches tagged ``bar:<method>``)."""
    out: dict[str, set[str]] = {}
    for ax in fig.axes:
        for p in ax.patches:
            gid = p.get_gid() or ""
            if gid.startswith("bar:"):
                out.setdefault(gid[4:], set()).add(to_hex(p.get_facecolor()))
    return out


def test_a_method_has_the_same_colour_in_every_figure(tmp_path, captured):
    figures.write_figures(_cells(), tmp_path)
    assert {"table1_static.png", "table2_dynamic.png", "ablations.png", "stages_pnp_box.png"} <= set(captured)
    seen: dict[str, set[str]] = {}
    for fig in captured.values():
        for m, cols in _bar_colours(fig).items():
            seen.setdefault(m, set()).update(cols)
    assert {"sid-closed", "dp3", "sid-closed-noaug", "my-plugin"} <= set(seen)
    for m, cols in seen.items():
        assert cols == {figures.colour(m)}, (m, cols)
    # sid-closed is drawn in the Table I, Table II, ablation and stage figures: one colour in all
    t1, t2, ab = (_bar_colours(captured[k]) for k in ("table1_static.png", "table2_dynamic.png", "ablations.png"))
    assert t1["sid-closed"] == t2["sid-closed"] == ab["sid-closed"] == {figures.COLOURS["sid-closed"]}


def test_every_registered_method_has_its_own_fixed_colour():
    assert set(REGISTERED) <= set(figures.COLOURS)
    assert len(set(figures.COLOURS.values())) == len(figures.COLOURS)
    assert not set(figures.FALLBACK_PALETTE) & set(figures.COLOURS.values())


def test_an_unknown_name_gets_a_stable_colour_of_the_fallback_palette():
    c = figures.colour("my-plugin")
    assert c in figures.FALLBACK_PALETTE and c == figures.colour("my-plugin")
    # the same in another process with another string-hash seed (not Python's hash())
    code = "from bench.figures import colour; import json; print(json.dumps([colour('my-plugin'), colour('x.py:Y')]))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "12345"})
    assert json.loads(out.stdout) == [c, figures.colour("x.py:Y")]
    assert len({figures.colour(f"plugin-{i}") for i in range(40)}) > 3  # spread over the palette


def test_the_paper_table_figures_hold_no_ablation_and_the_ablation_figure_does(tmp_path, captured):
    cells = _cells()
    figures.write_figures(cells, tmp_path)
    for key in TABLES:
        fig = captured[f"{key}.png"]
        drawn = set(_bar_colours(fig))
        labels = {t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()}
        assert not drawn & {*figures.ABLATIONS, "my-plugin"}, (key, drawn)
        assert not labels & {*figures.ABLATIONS, "my-plugin"}, (key, labels)
        assert drawn <= set(figures.MAIN_METHODS)
    assert {"sid-closed", "sid-open", "dp3"} <= set(_bar_colours(captured["table1_static.png"]))
    ab = _bar_colours(captured["ablations.png"])
    assert set(ab) == {"sid-closed", "sid-open", "sid-closed-noaug", "sid-closed-icp", "my-plugin"}
    groups = dict(figures.ablation_groups(cells))
    assert list(groups) == [("pnp_box", "ood", "ood")]  # only the cell where the variants have records
    assert groups[("pnp_box", "ood", "ood")][:2] == ["sid-closed", "sid-open"]
    stages = _bar_colours(captured["stages_pnp_box.png"])
    assert not set(stages) & {*figures.ABLATIONS, "my-plugin"} and {"sid-closed", "act", "dp3"} <= set(stages)


def test_bench_tables_writes_every_figure(tmp_path):
    res = tmp_path / "results"
    d = res / "runs" / "hand_made"
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _records()))
    out = write_tables(res, 1000, current_env=lambda t, s, st: "e1", current_method=lambda m: "m1")
    want = {f"{k}.png" for k in TABLES} | {"ablations.png", "stages_pnp_box.png"}
    assert {p.name for p in (res / "figures").iterdir()} == want
    for name in want:
        p = res / "figures" / name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000 and p in out["written"]
    # only some grids: only their figures
    sub = tmp_path / "only"
    (sub / "runs").mkdir(parents=True)
    (sub / "runs" / "hand_made").symlink_to(d, target_is_directory=True)
    write_tables(sub, 1000, only=["stages"], current_env=lambda t, s, st: "e1", current_method=lambda m: "m1")
    assert {p.name for p in (sub / "figures").iterdir()} == {"stages_pnp_box.png"}
