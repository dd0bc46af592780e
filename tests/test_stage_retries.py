"""scripts/stage_retries.py: per stage, passes, failures, and the passes that came after a retry."""

from __future__ import annotations

from script_loader import load_script

sr = load_script("stage_retries")


def _rec(stages: list[bool], handovers: list[list], reason: str | None = None) -> dict:
    return {"stage_success": stages, "failure_reason": reason, "policy_stats": {"handovers": handovers}}


def test_stage_rows_count_reached_passed_failures_and_retries():
    recs = [
        _rec([True, True], [[0, 0.1], [1, 0.2]]),                      # both stages at the first try
        _rec([True, True], [[0, 0.3], [0, 0.1], [1, 0.1]]),            # stage 0 passed after a retry
        _rec([True, False], [[0, 0.1], [1, 0.2], [1, 0.1]], "timeout"),  # retried in stage 1, still failed
        _rec([False, False], [[0, 0.5]], "terminated"),                 # never reached stage 1
    ]
    rows = sr.stage_rows(recs)
    assert [(r["reached"], r["passed"], r["retried"]) for r in rows] == [(4, 3, 1), (3, 2, 0)]
    assert rows[0]["fails"] == {"terminated": 1} and rows[1]["fails"] == {"timeout": 1}
    assert rows[0]["handover_median"] == 0.2 and rows[1]["handover_median"] == 0.2  # first handover per episode
