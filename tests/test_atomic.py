"""bench.atomic: a write that fails leaves the old file and no temp file; a clean one replaces it."""

import json

import pytest

from bench.atomic import atomic_path, write_json_atomic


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
