"""`bench report train` (bench.reports): the flatness measure the issue's convergence condition reads, and bad input."""

from __future__ import annotations

import pytest

from bench.cli import main
from bench.reports import flatness


def test_flatness_compares_the_two_halves_of_the_last_fifth():
    falling = [[s, 1.0 / s] for s in range(10, 1001, 10)]
    flat = [[s, 0.5 if s < 800 else 0.1] for s in range(10, 1001, 10)]
    f = flatness(falling)
    assert f["ratio"] < 0.95  # still falling over the last 20 %
    g = flatness(flat)
    assert g["ratio"] == pytest.approx(1.0) and g["last20_first_half"] == pytest.approx(0.1)


def test_report_refuses_an_unknown_method_and_an_untrained_checkpoint_without_writing(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("SID_BENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "report.json"
    assert main(["report", "train", "--method", "no-such-method", "--task", "open_drawer", "--out", str(out)]) == 2
    assert "unknown method" in capsys.readouterr().err
    assert main(["report", "train", "--method", "act", "--task", "open_drawer", "--out", str(out)]) == 2
    assert "bench train --method act" in capsys.readouterr().err
    assert main(["report", "train", "--method", "act", "--task", "nope", "--out", str(out)]) == 2
    assert "unknown task" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "cache").exists()  # nothing recorded, nothing written


@pytest.mark.parametrize("args, needle", [
    (["report", "demos", "--task", "nope"], "unknown task"),
    (["report", "expert", "--task", "nope"], "unknown task"),
    (["report", "expert", "--cells", "id@ood"], "--cells"),
    (["report", "keyframes", "--task", "nope"], "unknown task"),
    (["report", "keyframes", "--n", "0"], "--n 0"),
])
def test_other_reports_refuse_bad_input_without_writing(args, needle, capsys, _results_in_tmp):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert not _results_in_tmp.exists()
