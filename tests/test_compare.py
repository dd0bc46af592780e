"""`bench compare` (bench.analysis.compare): two configs of one method paired on the same episodes of a cell."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.analysis import CellQuery, RecordsError, compare
from bench.cli import main


def _rec(h: str, trial: int, success: bool, steps: int, env: str = "e1", method: str = "m") -> dict:
    return {"method": method, "method_hash": h, "env_hash": env, "demo_set": "d", "profile": "paper", "stream": "ood",
            "trial": trial, "seed": 1000 + trial, "success": success, "steps": steps, "git_rev": "x"}


def _write(tmp_path: Path, recs: list[dict]) -> Path:
    d = tmp_path / "runs" / "toy_ood_seed1000_paper"
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    return tmp_path


def _compare(root: Path, a: str, b: str) -> int:
    return main(["compare", "--task", "toy", "--setting", "ood", "--results", str(root), a, b])


def test_pairs_by_trial_counts_won_lost_and_alike(tmp_path, capsys):
    new = [(True, 100), (True, 120), (False, 400), (True, 90)]
    old = [(False, 400), (True, 120), (False, 400), (True, 95)]
    recs = [_rec("aaa111", i, s, n) for i, (s, n) in enumerate(new)] + [_rec("bbb222", i, s, n) for i, (s, n) in enumerate(old)]
    root = _write(tmp_path, recs)
    assert _compare(root, "m:aaa", "m:bbb") == 0
    out = capsys.readouterr().out
    assert "m:aaa (aaa111): 3/4" in out and "m:bbb (bbb222): 2/4" in out
    assert "won 1, lost 0" in out and "2 alike step for step" in out  # trials 1 and 2 ran alike
    c = compare(CellQuery("toy", "ood", results=root), "m:aaa", "m:bbb")
    assert (c.won, c.lost, c.pairs, c.alike, c.common) == (1, 0, 4, 2, 4)


def test_refuses_an_ambiguous_or_missing_side(tmp_path, capsys):
    root = _write(tmp_path, [_rec("aaa111", 0, True, 1), _rec("aab222", 0, False, 1)])
    assert _compare(root, "m:aa", "m:aab") == 2
    assert "matches method hashes" in capsys.readouterr().err
    assert _compare(root, "m:aaa", "m:ccc") == 2
    assert "no records of m:ccc" in capsys.readouterr().err
    with pytest.raises(RecordsError, match="matches method hashes"):
        compare(CellQuery("toy", "ood", results=root), "m:aa", "m:aab")


def test_sides_on_different_scene_configs_count_alike_trials_but_get_no_mcnemar(tmp_path, capsys):
    recs = [_rec("aaa111", i, s, n, env="e1new") for i, (s, n) in enumerate([(True, 100), (False, 400), (True, 90)])]
    recs += [_rec("aaa111", i, s, n, env="e2old") for i, (s, n) in enumerate([(True, 100), (False, 400), (True, 95)])]
    root = _write(tmp_path, recs)
    assert _compare(root, "m:aaa@e1", "m:aaa@e2") == 0
    out = capsys.readouterr().out
    assert "m:aaa@e1 (aaa111): 2/3" in out and "m:aaa@e2 (aaa111): 2/3" in out
    assert "no McNemar" in out and "2 of 3 trials alike step for step" in out and "won" not in out
    assert _compare(root, "m:aaa@e", "m:aaa@e1") == 2
    assert "env hashes" in capsys.readouterr().err


def test_file_option_reads_an_experiments_copy(tmp_path, capsys):
    path = tmp_path / "copy.jsonl"
    path.write_text("".join(json.dumps(_rec("aaa111", i, True, 10)) + "\n" for i in range(2)))
    assert main(["compare", "--task", "toy", "--setting", "ood", "--file", str(path), "m", "m:aaa"]) == 0
    assert "paired 2: m won 0, lost 0" in capsys.readouterr().out


def test_unknown_method_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SID_BENCH_CACHE", str(tmp_path / "cache"))
    root = _write(tmp_path, [_rec("aaa111", 0, True, 1)])
    before = sorted(p for p in tmp_path.rglob("*"))
    assert _compare(root, "m", "no-such-method") == 2
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "unknown method 'no-such-method'" in lines[0], captured.err
    assert captured.out == ""
    assert sorted(p for p in tmp_path.rglob("*")) == before  # nothing written, not even a cache dir
    assert _compare(tmp_path / "elsewhere", "m", "m") == 2  # no records there: also one line, exit 2
    assert "no records at" in capsys.readouterr().err
