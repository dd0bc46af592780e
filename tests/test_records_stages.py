"""`bench records stages` (bench.analysis.stage_rows): per stage, passes, failures, and the passes after a retry."""

from __future__ import annotations

import json

from bench.analysis import stage_rows
from bench.cli import main


def _rec(stages: list[bool], handovers: list[list], reason: str | None = None) -> dict:
    return {"stage_success": stages, "failure_reason": reason, "policy_stats": {"handovers": handovers}}


RECS = [
    _rec([True, True], [[0, 0.1], [1, 0.2]]),                      # both stages at the first try
    _rec([True, True], [[0, 0.3], [0, 0.1], [1, 0.1]]),            # stage 0 passed after a retry
    _rec([True, False], [[0, 0.1], [1, 0.2], [1, 0.1]], "timeout"),  # retried in stage 1, still failed
    _rec([False, False], [[0, 0.5]], "terminated"),                 # never reached stage 1
]


def test_stage_rows_count_reached_passed_failures_and_retries():
    rows = stage_rows(RECS)
    assert [(r["reached"], r["passed"], r["retried"]) for r in rows] == [(4, 3, 1), (3, 2, 0)]
    assert rows[0]["fails"] == {"terminated": 1} and rows[1]["fails"] == {"timeout": 1}
    assert rows[0]["handover_median"] == 0.2 and rows[1]["handover_median"] == 0.2  # first handover per episode


def test_records_stages_prints_each_stage_of_a_side(tmp_path, capsys):
    meta = {"method": "m", "method_hash": "aaa111", "env_hash": "e1", "demo_set": "d", "profile": "paper", "stream": "ood",
            "seed": 1000, "steps": 10, "git_rev": "x"}
    path = tmp_path / "cell.jsonl"
    path.write_text("".join(json.dumps({**meta, **r, "trial": i, "success": all(r["stage_success"])}) + "\n"
                            for i, r in enumerate(RECS)))
    assert main(["records", "stages", "--task", "toy", "--setting", "ood", "--file", str(path), "m:aaa"]) == 0
    out = capsys.readouterr().out
    assert "m:aaa (aaa111) toy ood@ood: 2/4 succeeded" in out
    assert "stage 0: passed 3/4 (failed: 1 terminated); first handover ‖f‖ median 0.200; passes after a retry 1" in out
    assert "stage 1: passed 2/3 (failed: 1 timeout)" in out
