"""Atomic file writes: whatever is written goes to a temp file beside the target and is renamed
over it only when complete, so a killed run never leaves a half-written file under results/ or in
the cache (the reader sees the old file or the new one)."""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path, keep_suffix: bool = False) -> Iterator[Path]:
    """Yield a temp path beside ``path``; rename it over ``path`` on a clean exit, remove it on an
    error. ``keep_suffix`` ends the temp name with the target's suffix, for writers that pick the
    format from it (matplotlib, imageio); otherwise it ends in ``.tmp-<pid>``, which no glob on the
    target's suffix picks up."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}" + (path.suffix if keep_suffix else ""))
    try:
        yield tmp
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | Path, obj, indent: int | None = 1) -> None:
    """JSON with ``default=str`` (paths, numpy scalars' reprs) so a record never fails to serialise."""
    write_text_atomic(path, json.dumps(obj, indent=indent, default=str))


_TMP_PID = re.compile(r"\.tmp-(?:[0-9a-f]+-)?(\d+)(?:\.[A-Za-z0-9]+)?$")


def sweep_dead_tmp(root: str | Path) -> list[Path]:
    """Remove the temp files of :func:`atomic_path` and the temp directories of a demo recording
    (``.tmp-<set id>-<pid>``) under ``root`` whose process is gone: a run killed by a signal never
    reaches its cleanup. Those of live processes stay. Returns what was removed."""
    removed = []
    for p in sorted(Path(root).rglob("*.tmp-*")):
        m = _TMP_PID.search(p.name)
        if m is None or _pid_alive(int(m.group(1))) or not (p.exists() or p.is_symlink()):
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True
