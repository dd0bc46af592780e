"""`bench records regions` (bench.analysis.bins_along): a cell's episodes split along each placed object's coordinates."""

from __future__ import annotations

import json

from bench.analysis import bins_along
from bench.cli import main


def _rec(trial: int, y: float, success: bool, reason: str | None = None, ik: int = 0) -> dict:
    return {"method": "m", "method_hash": "aaa111", "env_hash": "e1", "demo_set": "d", "profile": "paper",
            "stream": "ood", "trial": trial, "seed": 1000 + trial, "success": success, "steps": 100,
            "failure_reason": reason, "ik_failures": ik, "git_rev": "x",
            "placement": {"rack": [0.1 * trial, y, 0.0]}, "policy_stats": {"field_calls": 2, "recoveries": 0}}


def test_bins_split_by_coordinate_and_count_failure_kinds(tmp_path, capsys):
    # the low-y half fails (one timeout with IK failures, one "terminated"), the high-y half succeeds
    recs = [_rec(0, -0.2, False, "timeout", 30), _rec(1, -0.1, False, "terminated"), _rec(2, 0.2, True), _rec(3, 0.3, True)]
    b = bins_along(recs, "rack", 1, 2)
    assert [(x["n"], x["success"], x["timeouts"], x["ik"]) for x in b] == [(2, 0, 1, 1), (2, 2, 0, 0)]
    assert (b[0]["lo"], b[0]["hi"], b[1]["lo"], b[1]["hi"]) == (-0.2, -0.1, 0.2, 0.3)
    d = tmp_path / "runs" / "toy_ood_seed1000_paper"
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    cell = ["records", "regions", "--task", "toy", "--setting", "ood", "--results", str(tmp_path)]
    assert main([*cell, "--bins", "2", "--list", "m:aaa"]) == 0
    out = capsys.readouterr().out
    assert "2/4 succeeded" in out
    assert "[-0.200, -0.100] 0/2 (fail: 1 timeout, 1 IK)" in out and "[+0.200, +0.300] 2/2" in out
    assert "trial   0" in out  # --list: every episode
    assert main([*cell, "--bins", "0", "m:aaa"]) == 2
    err = capsys.readouterr().err
    assert "--bins 0" in err and len(err.strip().splitlines()) == 1
