"""scripts/pair_configs.py: two configs of one method paired on the same episodes of a cell."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from script_loader import load_script

pair_configs = load_script("pair_configs")


def _rec(h: str, trial: int, success: bool, steps: int, env: str = "e1") -> dict:
    return {"method": "m", "method_hash": h, "env_hash": env, "demo_set": "d", "profile": "paper", "stream": "ood",
            "trial": trial, "seed": 1000 + trial, "success": success, "steps": steps, "git_rev": "x"}


def _write(tmp_path: Path, recs: list[dict]) -> Path:
    d = tmp_path / "runs" / "toy_ood_seed1000_paper"
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    return tmp_path


def test_pairs_by_trial_counts_won_lost_and_alike(tmp_path, capsys):
    new = [(True, 100), (True, 120), (False, 400), (True, 90)]
    old = [(False, 400), (True, 120), (False, 400), (True, 95)]
    recs = [_rec("aaa111", i, s, n) for i, (s, n) in enumerate(new)] + [_rec("bbb222", i, s, n) for i, (s, n) in enumerate(old)]
    root = _write(tmp_path, recs)
    pair_configs.main(["--task", "toy", "--setting", "ood", "--results", str(root), "m:aaa", "m:bbb"])
    out = capsys.readouterr().out
    assert "m:aaa (aaa111): 3/4" in out and "m:bbb (bbb222): 2/4" in out
    assert "won 1, lost 0" in out and "2 alike step for step" in out  # trials 1 and 2 ran alike


def test_refuses_an_ambiguous_or_missing_side(tmp_path):
    root = _write(tmp_path, [_rec("aaa111", 0, True, 1), _rec("aab222", 0, False, 1)])
    with pytest.raises(SystemExit, match="matches method hashes"):
        pair_configs.main(["--task", "toy", "--setting", "ood", "--results", str(root), "m:aa", "m:aab"])
    with pytest.raises(SystemExit, match="no records of m:ccc"):
        pair_configs.main(["--task", "toy", "--setting", "ood", "--results", str(root), "m:aaa", "m:ccc"])


def test_sides_on_different_scene_configs_count_alike_trials_but_get_no_mcnemar(tmp_path, capsys):
    recs = [_rec("aaa111", i, s, n, env="e1new") for i, (s, n) in enumerate([(True, 100), (False, 400), (True, 90)])]
    recs += [_rec("aaa111", i, s, n, env="e2old") for i, (s, n) in enumerate([(True, 100), (False, 400), (True, 95)])]
    root = _write(tmp_path, recs)
    pair_configs.main(["--task", "toy", "--setting", "ood", "--results", str(root), "m:aaa@e1", "m:aaa@e2"])
    out = capsys.readouterr().out
    assert "m:aaa@e1 (aaa111): 2/3" in out and "m:aaa@e2 (aaa111): 2/3" in out
    assert "no McNemar" in out and "2 of 3 trials alike step for step" in out and "won" not in out
    with pytest.raises(SystemExit, match="env hashes"):
        pair_configs.main(["--task", "toy", "--setting", "ood", "--results", str(root), "m:aaa@e", "m:aaa@e1"])
