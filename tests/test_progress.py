"""bench.progress: a tqdm bar with rate and ETA on a terminal (or when forced on), a quiet bar that
only counts off one (or when forced off); the training printer's bar and its short lines."""

import io
import re

import pytest

from bench import progress as bp


class _Tty(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture(autouse=True)
def _no_env(monkeypatch):
    monkeypatch.delenv(bp.ENV, raising=False)


def test_enabled_follows_the_stream_and_the_variable(monkeypatch):
    assert not bp.enabled(io.StringIO()) and bp.enabled(_Tty())
    monkeypatch.setenv(bp.ENV, "0")
    assert not bp.enabled(_Tty())
    monkeypatch.setenv(bp.ENV, "1")
    assert bp.enabled(io.StringIO())
    monkeypatch.setenv(bp.ENV, "maybe")  # anything else: the stream decides
    assert not bp.enabled(io.StringIO()) and bp.enabled(_Tty())


def test_off_a_terminal_the_bar_counts_and_writes_nothing():
    buf = io.StringIO()
    bar = bp.progress(10, "[cell]", "ep", file=buf)
    assert bar.disable and isinstance(bar, bp.QuietBar)
    for i in range(10):
        bar.update(1)
        bar.set_postfix_str(f"success {i + 1}/{i + 1}")
        bar.set_postfix(loss=0.5, refresh=False)
    bar.close()
    assert bar.n == 10 and bar.total == 10 and buf.getvalue() == ""


def test_forced_off_on_a_terminal_writes_nothing(monkeypatch):
    monkeypatch.setenv(bp.ENV, "0")
    buf = _Tty()
    with bp.progress(5, "x", file=buf) as bar:
        bar.update(5)
    assert bar.n == 5 and buf.getvalue() == ""


def test_forced_on_renders_a_bar_with_rate_and_eta(monkeypatch):
    monkeypatch.setenv(bp.ENV, "1")
    buf = io.StringIO()
    bar = bp.progress(20, "[sid] policy", "step", file=buf, mininterval=0)
    assert not bar.disable
    for _ in range(20):
        bar.update(1)
        bar.set_postfix_str("loss 0.1234", refresh=False)
    assert bar.n == 20
    bar.close()
    out = buf.getvalue()
    last = out.split("\r")[-1]
    assert "[sid] policy" in last and "20/20" in last and "loss 0.1234" in last, out
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d, *[\d.]+ ?(step/s|s/step)", last), last  # elapsed<ETA, rate
    assert re.search(r"<\d\d:\d\d", out.split("\r")[2]), out  # an ETA while it runs, not only at the end


def test_a_resumed_bar_counts_from_its_initial(monkeypatch):
    monkeypatch.setenv(bp.ENV, "1")
    buf = io.StringIO()
    bar = bp.progress(10, "resumed", "step", initial=4, file=buf)
    for _ in range(6):
        bar.update(1)
    bar.close()
    assert bar.n == 10 and "10/10" in buf.getvalue().split("\r")[-1]
    q = bp.progress(10, "resumed", initial=4, file=io.StringIO())
    q.update(6)
    assert q.n == 10


def test_training_printer_off_a_terminal_prints_about_ten_lines(capsys):
    from baselines.common.checkpoint import progress_printer

    p = progress_printer("act", "pnp_box")
    for step in range(1, 101):
        p(step, 100, 1.0 / step)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 10 and err[-1].startswith("[act] pnp_box: step 100/100 loss 0.0100"), err


def test_training_printer_on_a_terminal_draws_one_bar_with_the_loss(capsys, monkeypatch):
    from baselines.common.checkpoint import progress_printer

    monkeypatch.setenv(bp.ENV, "1")
    p = progress_printer("dp3", "open_drawer")
    for step in range(5, 101):  # resumed after step 4
        p(step, 100, 0.25)
    err = capsys.readouterr().err
    assert "step 10/100" not in err  # no periodic lines: the bar
    last = err.strip().split("\r")[-1]
    assert "[dp3] open_drawer train" in last and "100/100" in last and "loss 0.2500" in last, err


def test_demo_progress_lines_off_a_terminal_and_a_bar_on_one(capsys, monkeypatch):
    from bench.cli import _DemoProgress

    p = _DemoProgress("open_drawer", "id")
    for done in [*range(1, 21), 20]:  # several processes may report the last success twice
        p(done, 20, done + 1)
    p.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 10 and err[-1].startswith("[demos open_drawer id] 20/20 recorded (21 attempts"), err
    monkeypatch.setenv(bp.ENV, "1")
    p = _DemoProgress("open_drawer", "id")
    for done in [*range(1, 21), 20]:
        p(done, 20, done + 1)
    p.close()
    err = capsys.readouterr().err
    assert "recorded (" not in err and "20/20" in err.strip().split("\r")[-1] and "21 attempts" in err, err
