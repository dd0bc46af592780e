"""Progress bars of the long commands (``bench run``, ``bench demos``, ``bench train`` and the
trainings they start): a tqdm bar with rate and ETA when stderr is a terminal, nothing otherwise.

:func:`progress` returns a real ``tqdm`` bar on a terminal and a :class:`QuietBar` (the same calls,
drawing nothing) off one, so callers update either alike and print their own short lines where
``bar.disable`` is true. ``SID_BENCH_PROGRESS=0`` turns the bars off on a terminal too,
``SID_BENCH_PROGRESS=1`` draws them on any stream (a log file, a test's StringIO).

Display only: nothing here touches what is trained or recorded. No other project module is
imported (bench, sid and baselines all use this one).
"""

from __future__ import annotations

import os
import sys
from typing import IO, Any

ENV = "SID_BENCH_PROGRESS"
_OFF, _ON = {"0", "false", "no", "off"}, {"1", "true", "yes", "on"}


def enabled(file: IO | None = None) -> bool:
    """Whether bars are drawn on ``file`` (stderr by default): ``$SID_BENCH_PROGRESS`` if it is set to
    0/1 (false/true, no/yes, off/on), else whether the stream is a terminal."""
    v = os.environ.get(ENV, "").strip().lower()
    if v in _OFF:
        return False
    if v in _ON:
        return True
    f = sys.stderr if file is None else file
    try:
        return bool(f.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class QuietBar:
    """The tqdm calls the project uses, counting but drawing nothing (``disable`` is true, as on a
    disabled tqdm bar)."""

    disable = True

    def __init__(self, total: int | None = None, initial: int = 0):
        self.total, self.n, self.postfix = total, initial, ""

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix(self, ordered_dict=None, refresh: bool = True, **kwargs) -> None:
        items = {**(ordered_dict or {}), **kwargs}
        self.postfix = ", ".join(f"{k}={v}" for k, v in items.items())

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = str(s)

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        pass

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> QuietBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(total: int | None, desc: str = "", unit: str = "it", *, initial: int = 0, file: IO | None = None,
             leave: bool = True, **kwargs: Any):
    """A tqdm bar of ``total`` ``unit`` on ``file`` (stderr) — n/total, elapsed<ETA, rate — when
    :func:`enabled`, else a :class:`QuietBar`. ``initial`` counts work done before the bar (a resumed
    run): the rate is that of the work after it."""
    if not enabled(file):
        return QuietBar(total, initial)
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is pinned in requirements.lock; without it, no bars
        return QuietBar(total, initial)
    f = sys.stderr if file is None else file
    cols = _columns(f)  # a terminal of unknown size (0×0: a pty nobody sized, where tqdm draws nothing) gets 100×20
    width = {"dynamic_ncols": True} if cols else {} if cols is None else {"ncols": 100, "nrows": 20}
    return tqdm(total=total, desc=desc, unit=unit, initial=initial, file=f, leave=leave, **{**width, **kwargs})


def _columns(f: IO) -> int | None:
    """The terminal's width, 0 where unknown, None where ``f`` is no terminal's."""
    try:
        return os.get_terminal_size(f.fileno()).columns
    except (AttributeError, ValueError, OSError):  # no file descriptor (io.UnsupportedOperation is an OSError)
        return None

