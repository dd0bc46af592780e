"""The out-of-tree example examples/sb3_ppo (a privileged Stable-Baselines3 PPO reference for
open_drawer): registered through the ``sid_bench.methods`` entry point, trained at smoke size and
evaluated by ``bench run`` like any method. Skipped where the example or stable-baselines3 is not
installed (``pip install --no-deps -e examples/sb3_ppo``; scripts/setup.sh does it)."""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (see examples/sb3_ppo/README.md)")
pytest.importorskip("sb3_ppo_bench", reason="the example package is not installed: pip install --no-deps -e examples/sb3_ppo")

RUN = ["run", "--task", "open_drawer", "--setting", "id", "--method", "sb3-ppo", "--profile", "smoke", "--trials", "2"]


def _bench(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "bench.cli", *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ})


def test_registered_through_the_entry_point():
    from bench.registry import load_method, registered

    entry = registered()["sb3-ppo"]
    assert entry.source == "sid-bench-sb3-ppo" and entry.target == "sb3_ppo_bench.method:SB3PPO"
    m = load_method("sb3-ppo")
    assert m.privileged and m.perception == "privileged-state" and m.demos is None
    assert m.config()["stable_baselines3"]


def test_other_tasks_are_refused():
    from sb3_ppo_bench.method import SB3PPO

    from bench.contract import PROFILES

    with pytest.raises(ValueError, match="open_drawer"):
        SB3PPO().train(None, "pnp_box", PROFILES["smoke"])


def test_smoke_train_and_bench_run_resumes(tmp_path, monkeypatch):
    cache, results = tmp_path / "cache", tmp_path / "results"
    monkeypatch.setenv("SID_BENCH_CACHE", str(cache))
    monkeypatch.setenv("SID_BENCH_RESULTS", str(results))
    r = _bench(*RUN, "--results", str(results), "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["trials"] == 2
    path = results / "runs" / "open_drawer_id_seed0_smoke" / "episodes.jsonl"
    recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    assert len(recs) == 2
    assert all(rec["method"] == "sb3-ppo" and rec["privileged"] is True for rec in recs)
    assert all(rec["perception"] == "privileged-state" for rec in recs)
    assert not any(str(rec["failure_reason"]).startswith("policy_error") for rec in recs), recs
    assert sorted(rec["trial"] for rec in recs) == [0, 1]
    models = list((cache / "checkpoints" / "sb3-ppo").glob("open_drawer-*/model.zip"))
    assert len(models) == 1
    log = json.loads((models[0].parent / "train_log.json").read_text())
    assert log["timesteps"] >= 2048 and log["profile"] == "smoke"
    mtime = models[0].stat().st_mtime

    r = _bench(*RUN, "--results", str(results), "--json")  # the same run again: everything is recorded
    assert r.returncode == 0, r.stderr[-3000:]
    assert len([line for line in path.read_text().splitlines() if line.strip()]) == 2
    assert models[0].stat().st_mtime == mtime  # the checkpoint was reused, not retrained
