import json
import os
import subprocess
import sys

import pytest

BENCH = [sys.executable, "-m", "bench.cli"]


def _run(*args, timeout=600):
    return subprocess.run([*BENCH, *args], capture_output=True, text=True, timeout=timeout, env={**os.environ})


@pytest.mark.parametrize("args, needle", [
    (["run", "--task", "nope", "--setting", "id"], "unknown task"),
    (["run", "--task", "pnp_box", "--setting", "windy"], "unknown setting"),
    (["run", "--task", "pnp_box", "--setting", "id", "--method", "magic"], "unknown method"),
    (["run", "--task", "pnp_box", "--setting", "id", "--stream", "workspace"], "has streams"),
    (["run", "--task", "pnp_box", "--setting", "id", "--trials", "0"], "--trials"),
    (["list", "colours"], "invalid choice"),
])
def test_bad_input_exits_2_with_one_line(args, needle):
    r = _run(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_list():
    r = _run("list", "tasks")
    assert r.returncode == 0 and "pnp_box" in r.stdout
    r = _run("list", "settings")
    assert all(s in r.stdout for s in ("id", "ood", "dynamic", "clutter"))


def test_run_json_summary():
    r = _run("run", "--task", "pnp_box", "--setting", "id", "--trials", "1", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["trials"] == 1 and s["success_rate"] == 1.0
    assert len(s["stage_success"]) == 3 and s["average_length"] == 3.0
