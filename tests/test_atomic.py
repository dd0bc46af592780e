"""bench.atomic: a write that fails leaves the old file and no temp file; a clean one replaces it; what
killed runs left behind is swept, a live run's kept."""

import json
import os
import subprocess
import sys

import pytest

from bench.atomic import atomic_path, sweep_dead_tmp, write_json_atomic


def test_failed_write_keeps_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "sub" / "table.json"
    write_json_atomic(target, {"v": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"v": 2, "trunc')
            raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"v": 1}
    assert sorted(p.name for p in target.parent.iterdir()) == ["table.json"]


def test_clean_write_replaces_and_temp_name_escapes_suffix_globs(tmp_path):
    target = tmp_path / "a.json"
    with atomic_path(target) as tmp:
        tmp.write_text("{}")
        assert tmp.exists() and list(tmp_path.glob("*.json")) == []
    write_json_atomic(target, [1, 2])
    assert json.loads(target.read_text()) == [1, 2]
    with atomic_path(tmp_path / "fig.png", keep_suffix=True) as tmp:
        assert tmp.suffix == ".png" and tmp.name != "fig.png"
        tmp.write_bytes(b"x")
    assert (tmp_path / "fig.png").read_bytes() == b"x"


def test_what_killed_runs_left_in_the_cache_is_swept_and_a_live_runs_kept(tmp_path):
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()  # a pid whose process is gone
    dead_dir = tmp_path / "demos" / "t" / f".tmp-0123456789ab-{done.pid}"  # a killed recording
    live_dir = tmp_path / "demos" / "t" / f".tmp-0123456789ab-{os.getpid()}"
    for d in (dead_dir, live_dir):
        (d / "w0").mkdir(parents=True)
    dead_files = [tmp_path / f"meta.json.tmp-{done.pid}", tmp_path / "a" / f"curve.tmp-{done.pid}.png"]
    keep = [tmp_path / f"meta.json.tmp-{os.getpid()}", tmp_path / "a" / "model.pt", tmp_path / "a" / "notes.tmp-x"]
    for f in dead_files + keep:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text("x")
    assert sorted(sweep_dead_tmp(tmp_path)) == sorted([dead_dir, *dead_files])
    assert not dead_dir.exists() and live_dir.exists() and all(f.exists() for f in keep)
    assert not any(f.exists() for f in dead_files)
