"""The evaluator: reproducible records (W=1 twice, W=2), kill -9 and resume, plugin loading."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from bench.contract import get_profile
from bench.evaluator import evaluate
from bench.records import read_all, record_key
from bench.registry import load_method

# A stochastic policy: the expert with noise on its target and a random give-up, all drawn from
# episode.rng in every act(), so outcomes (steps, success, failure) depend on the episode seed.
NOISY = '''
import numpy as np
from bench.contract import Method
from baselines.expert import ExpertPolicy


class NoisyPolicy:
    def __init__(self, task):
        self.expert = ExpertPolicy(task)

    def reset(self, episode):
        self.rng = episode.rng
        self.expert.reset(episode)

    def act(self, obs):
        out = self.expert.act(obs)
        a = out["action"].copy()
        a[:3] += self.rng.normal(0.0, 0.01, 3)
        return {"action": a, "terminate": bool(self.rng.random() < 0.03)}


class Noisy(Method):
    name = "noisy-expert"
    privileged = True  # the expert plus noise: it reads sim state
    observations = ("state",)
    eval_streams = ("id", "workspace")

    def train(self, demos, task, profile):
        return NoisyPolicy(task)
'''

OUTCOME = ("trial", "seed", "success", "steps", "failure_reason", "stage_steps", "average_length")


def _plugin(tmp_path: Path) -> str:
    f = tmp_path / "noisy_plugin.py"
    f.write_text(NOISY)
    return f"{f}:Noisy"


def _outcomes(results: Path) -> dict:
    recs = read_all(results).records
    return {record_key(r): tuple(json.dumps(r[k]) for k in OUTCOME) for r in recs}


def test_same_command_twice_and_two_workers_give_identical_records(tmp_path):
    spec = _plugin(tmp_path)
    runs = {}
    for name, workers in (("a", 1), ("b", 1), ("c", 2)):
        res = tmp_path / name
        evaluate([load_method(spec)], "open_drawer", "id", trials=4, base_seed=0, profile=get_profile("smoke"),
                 results=res, workers=workers)
        runs[name] = _outcomes(res)
    assert len(runs["a"]) == 4
    assert runs["a"] == runs["b"] == runs["c"]
    # the noise matters: not every episode plays out the same way
    assert len({o[3] for o in runs["a"].values()}) > 1


def test_kill_minus_9_then_resume_records_every_key_once(tmp_path):
    spec = _plugin(tmp_path)
    res = tmp_path / "results"
    cmd = [sys.executable, "-m", "bench.cli", "run", "--task", "open_drawer", "--setting", "id", "--method", spec,
           "--trials", "4", "--results", str(res)]
    path = res / "runs" / "open_drawer_id_seed0_quick" / "episodes.jsonl"
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and not (path.exists() and path.read_bytes().count(b"\n") >= 1):
        time.sleep(0.2)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    first = path.read_bytes().count(b"\n")
    assert 1 <= first < 4, "the kill should land mid-run"
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "recorded before" in r.stderr
    recs = read_all(res).records
    keys = [record_key(x) for x in recs]
    assert len(keys) == len(set(keys)) == 4
    assert sorted(x["trial"] for x in recs) == [0, 1, 2, 3]
    # a third run has nothing left to do
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and len(read_all(res).records) == 4
    manifests = list((path.parent / "manifests").glob("*.json"))
    assert len(manifests) == 3
    last = max((json.loads(m.read_text()) for m in manifests), key=lambda m: m["started_utc"] + m["invocation"])
    assert last["ended_utc"] is not None and last["git_rev"]


def test_policy_exception_ends_episode_and_run_goes_on(tmp_path):
    f = tmp_path / "broken.py"
    f.write_text(NOISY + '''

class Broken(Noisy):
    name = "broken"

    def train(self, demos, task, profile):
        class P(NoisyPolicy):
            def act(self, obs):
                if self.rng.random() < 0.5:
                    raise RuntimeError("boom")
                return super().act(obs)
        return P(task)
''')
    res = tmp_path / "results"
    evaluate([load_method(f"{f}:Broken")], "open_drawer", "id", trials=3, base_seed=0, profile=get_profile("smoke"),
             results=res)
    recs = read_all(res).records
    assert len(recs) == 3
    assert any((r["failure_reason"] or "").startswith("policy_error: RuntimeError: boom") for r in recs)


def test_env_hash_is_the_same_in_every_process():
    """Record keys, demo ids and checkpoints hash env_config; a repr with a memory address in it
    (a closure in a placement rule did that for pnp_box) would make every process disagree."""
    import subprocess
    import sys

    from bench.env_config import env_hash
    from tasks.settings import SETTINGS

    cells = [(t, s, st) for t in ("pnp_box", "multi_pnp_box", "hang_tape", "open_drawer") for s in SETTINGS
             for st in SETTINGS[s].streams]
    code = ("import json, sys; from bench.env_config import env_hash; "
            "print(json.dumps([env_hash(*c) for c in json.loads(sys.argv[1])]))")
    out = subprocess.run([sys.executable, "-c", code, json.dumps(cells)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [env_hash(*c) for c in cells]
