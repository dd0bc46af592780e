"""The method contract is enforced by the evaluator: a non-privileged method gets no simulator and
no privileged observation, and says so in one clear line."""

import subprocess
import sys

import numpy as np
import pytest

from bench.contract import EpisodeContext, PrivilegedAccess

PLUGIN = '''
import numpy as np
from bench.contract import Method
from tasks.geometry import ee_pose_action


class Peeker:
    def reset(self, episode):
        self.env = episode.env  # a learned method reading the simulator

    def act(self, obs):
        return ee_pose_action(obs["proprio"]["ee_pose"], gripper=1.0)


class Peek(Method):
    name = "peek"
    observations = ("proprio",)
    eval_streams = ("id", "workspace")

    def train(self, demos, task, profile):
        return Peeker()


class StateReader(Peek):
    name = "state-reader"
    observations = ("state",)
'''


def test_a_non_privileged_context_refuses_the_simulator_but_gives_geometry():
    env = object()
    ctx = EpisodeContext("pnp_box", "clutter", "id", 0, 7, env, privileged=False)
    with pytest.raises(PrivilegedAccess, match="only a privileged method"):
        _ = ctx.env
    assert ctx.corrupt_segmentation and not EpisodeContext("pnp_box", "id", "id", 0, 7, env).corrupt_segmentation
    assert EpisodeContext("pnp_box", "id", "id", 0, 7, env).env is env  # the expert's (privileged) context
    assert isinstance(ctx.rng, np.random.Generator)


def _bench(tmp_path, *args):
    return subprocess.run([sys.executable, "-m", "bench.cli", *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)


def test_a_policy_that_reads_the_simulator_fails_its_episodes_with_the_reason(tmp_path, _results_in_tmp):
    (tmp_path / "peek.py").write_text(PLUGIN)
    r = _bench(tmp_path, "run", "--method", "peek.py:Peek", "--task", "open_drawer", "--setting", "id", "--trials", "1",
               "--profile", "smoke", "--results", str(_results_in_tmp))
    assert r.returncode == 0, r.stderr
    from bench.records import read_all

    (rec,) = read_all(_results_in_tmp).records
    assert not rec["success"] and rec["failure_reason"].startswith("policy_error: PrivilegedAccess")


def test_a_non_privileged_method_asking_for_state_is_refused(tmp_path, _results_in_tmp):
    (tmp_path / "peek.py").write_text(PLUGIN)
    r = _bench(tmp_path, "run", "--method", "peek.py:StateReader", "--task", "open_drawer", "--setting", "id",
               "--trials", "1", "--results", str(_results_in_tmp))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "privileged observation(s) state" in r.stderr
    assert not _results_in_tmp.exists()
