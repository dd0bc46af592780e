"""scripts/baseline_report.py: the flatness measure the issue's convergence condition reads."""

from __future__ import annotations

import pytest
from script_loader import load_script

baseline_report = load_script("baseline_report")


def test_flatness_compares_the_two_halves_of_the_last_fifth():
    falling = [[s, 1.0 / s] for s in range(10, 1001, 10)]
    flat = [[s, 0.5 if s < 800 else 0.1] for s in range(10, 1001, 10)]
    f = baseline_report.flatness(falling)
    assert f["ratio"] < 0.95  # still falling over the last 20 %
    g = baseline_report.flatness(flat)
    assert g["ratio"] == pytest.approx(1.0) and g["last20_first_half"] == pytest.approx(0.1)


def test_report_refuses_an_unknown_method_and_an_untrained_checkpoint_without_writing(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("SID_BENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "report.json"
    assert baseline_report.main(["--method", "no-such-method", "--task", "open_drawer", "--out", str(out)]) == 2
    assert "unknown method" in capsys.readouterr().err
    assert baseline_report.main(["--method", "act", "--task", "open_drawer", "--out", str(out)]) == 2
    assert "bench train --method act" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "cache").exists()  # nothing recorded, nothing written
