import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = [sys.executable, "-m", "bench.cli"]


def _run(*args, timeout=600):
    return subprocess.run([*BENCH, *args], capture_output=True, text=True, timeout=timeout, env={**os.environ})


@pytest.mark.parametrize("args, needle", [
    (["run", "--task", "nope", "--setting", "id"], "unknown task"),
    (["run", "--task", "pnp_box", "--setting", "windy"], "unknown setting"),
    (["run", "--task", "pnp_box", "--setting", "id", "--method", "magic"], "unknown method"),
    (["run", "--task", "pnp_box", "--setting", "id", "--stream", "workspace"], "has streams"),
    (["run", "--task", "pnp_box", "--setting", "id", "--trials", "0"], "--trials"),
    (["list", "colours"], "invalid choice"),
    (["run", "--task", "pnp_box", "--setting", "id", "--profile", "huge"], "unknown profile"),
    (["run", "--task", "pnp_box", "--setting", "id", "--workers", "0"], "--workers"),
    (["run", "--task", "pnp_box", "--setting", "id", "--method", "no_such_pkg.mod:Cls"], "cannot be imported"),
    (["run", "--task", "pnp_box", "--setting", "id", "--method", "/nonexistent/file.py:Cls"], "does not exist"),
    (["run", "--task", "pnp_box", "--setting", "id", "--method", "json:dumps"], "not a method"),
    (["tables"], "no records"),
    (["plan", "--table", "IV"], "unknown table"),
    (["train", "--method", "nope", "--task", "pnp_box"], "unknown method"),
    (["demos", "--task", "nope"], "unknown task"),
    (["demos", "--check", "/nonexistent.h5"], "no such file"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, needle, _results_in_tmp):
    r = _run(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not _results_in_tmp.exists()


def test_list():
    r = _run("list", "tasks")
    assert r.returncode == 0 and "pnp_box" in r.stdout
    r = _run("list", "settings")
    assert all(s in r.stdout for s in ("id", "ood", "dynamic", "clutter"))


def test_run_json_summary():
    r = _run("run", "--task", "pnp_box", "--setting", "id", "--method", "expert", "--trials", "1", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["trials"] == 1 and s["success_rate"] == 1.0
    assert len(s["stage_success"]) == 3 and s["average_length"] == 3.0


def _doc_section(doc: str, title: str) -> str:
    text = (Path(__file__).resolve().parents[1] / doc).read_text()
    return text.split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def test_the_documented_method_example_runs_as_written(tmp_path, monkeypatch):
    """docs/adding_a_method.md's example, its commands run as written from a fresh directory: the
    records land in outputs/ (bench run's default), never in the published results/."""
    monkeypatch.delenv("SID_BENCH_RESULTS", raising=False)
    sec = _doc_section("docs/adding_a_method.md", "A complete example")
    code = sec.split("```python", 1)[1].split("```", 1)[0]
    assert code.lstrip().startswith("# my_policy.py")
    (tmp_path / "my_policy.py").write_text(code)
    cmds = [ln.strip() for ln in sec.splitlines() if ln.strip().startswith(".venv/bin/bench")]
    assert any("--method my_policy.py:HoldStill" in c for c in cmds) and any(" tables" in c for c in cmds)
    env = {k: v for k, v in os.environ.items() if k != "SID_BENCH_RESULTS"}
    for c in cmds:
        args = c.split()[1:]
        r = subprocess.run([*BENCH, *args], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
        assert r.returncode == 0, (c, r.stderr[-2000:])
    from bench.records import read_all

    recs = read_all(tmp_path / "outputs").records
    assert sorted(r["trial"] for r in recs if r["method"] == "hold-still") == [0, 1]
    assert all(r["failure_reason"] == "terminated" for r in recs)  # it holds still, then gives up: an honest 0
    assert "hold-still" in (tmp_path / "outputs" / "tables" / "seed0" / "cells.md").read_text()  # the tuning seed's folder
    assert not (tmp_path / "results").exists()


def test_list_methods_finds_the_registered_ones():
    r = _run("list", "methods")
    assert r.returncode == 0
    for m in ("expert", "expert-noreplan", "expert-replay-nominal"):
        assert m in r.stdout
