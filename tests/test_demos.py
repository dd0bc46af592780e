"""Demo sets: deterministic recording, ManiSkill's own replay, relative-EE execution, geometry of
what is recorded (T^c_obj on the object's cloud, finger points through T^{ee}_c), the reader, and
clear errors for bad files."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from bench import demos
from bench.dataset import DemoWindows
from bench.demos import SUCCESS_HOLD_STEPS, DemoError, check_demo_file, demo_env, execute_relative, record_demo_set
from tasks.geometry import ee_pose_action, inv, pose_to_matrix


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    d = tmp_path_factory.mktemp("cache")
    mp.setenv("SID_BENCH_CACHE", str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def pnp_demo(cache):
    return record_demo_set("pnp_box", 1, "id", seed=0)


def _arrays(h5path):
    out = {}
    with h5py.File(h5path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def test_recording_the_same_seed_twice_gives_identical_arrays(cache):
    big = record_demo_set("open_drawer", 2, "id", seed=0)
    small = record_demo_set("open_drawer", 1, "id", seed=0)  # the first demo of the 2-demo set, copied
    assert small.meta["derived_from"] == big.id and small.id != big.id
    derived = _arrays(small.h5)
    direct = record_demo_set("open_drawer", 1, "id", seed=0, force=True)  # recorded again from scratch
    assert direct.id == small.id and "derived_from" not in direct.meta
    again = _arrays(direct.h5)
    assert derived.keys() == again.keys() and "traj_0/sid_bench/wrist/points" in derived
    for k in derived:
        np.testing.assert_array_equal(derived[k], again[k], err_msg=k)
    assert record_demo_set("open_drawer", 1, "id", seed=0).id == small.id  # reused, not re-recorded
    assert not [p for p in (cache / "demos" / "open_drawer").iterdir() if p.name.startswith(".tmp")]


def test_recording_in_two_processes_gives_the_same_set(cache):
    one = record_demo_set("open_drawer", 2, "id", seed=0)  # one process (or test 1's set)
    ref, ref_json = _arrays(one.h5), json.loads(one.h5.with_suffix(".json").read_text())["episodes"]
    two = record_demo_set("open_drawer", 2, "id", seed=0, force=True, workers=2)
    assert two.id == one.id and two.meta["workers"] == 2
    got = _arrays(two.h5)
    assert got.keys() == ref.keys()
    for k in ref:
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
    assert json.loads(two.h5.with_suffix(".json").read_text())["episodes"] == ref_json
    assert sorted(p.name for p in two.path.iterdir()) == ["meta.json", "trajectory.h5", "trajectory.json"]
    assert not [p for p in (cache / "demos" / "open_drawer").iterdir() if p.name.startswith(".tmp")]


def test_maniskill_replay_tool_replays_the_demo(pnp_demo):
    meta = json.loads(pnp_demo.h5.with_suffix(".json").read_text())
    assert meta["env_info"]["env_id"] == "tasks.envs.pnp_box:SID-PnPBox-v0"
    r = subprocess.run([sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(pnp_demo.h5),
                        "--use-first-env-state"], capture_output=True, text=True, timeout=600, cwd=pnp_demo.path,
                       env={**os.environ})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "1/1=100.00%" in r.stdout + r.stderr


def test_a_demo_ends_once_success_has_held(pnp_demo):
    """The recorded demo's last SUCCESS_HOLD_STEPS steps are successful and no earlier run was that long."""
    with h5py.File(pnp_demo.h5, "r") as f:
        ok = f["traj_0/success"][:]
    assert ok[-SUCCESS_HOLD_STEPS:].all()
    runs = np.convolve(ok.astype(int), np.ones(SUCCESS_HOLD_STEPS, int), "valid")
    assert (runs == SUCCESS_HOLD_STEPS).sum() == 1


class _Env:
    """Success per step from a script (the recorder only steps it)."""

    def __init__(self, successes):
        self.successes = list(successes)

    def step(self, a):
        return None, 0.0, False, False, {"success": np.array([self.successes.pop(0)])}


class _Expert:
    def __init__(self, done_after):
        self.n, self.done_after, self.done = 0, done_after, False

    def label(self):
        return {"stage": 0, "kind": "interact"}

    def act(self):
        self.n += 1
        self.done = self.n >= self.done_after
        return ee_pose_action(np.eye(4), 1.0)


@pytest.mark.parametrize("successes, done_after, steps, ok", [
    ([0, 1, 1, 0] + [1] * 5 + [1] * 10, 99, 9, True),  # a 2-step success is not held: ends at the 5th in a row
    ([0, 1, 1, 1] + [1] * 10, 2, 1 + SUCCESS_HOLD_STEPS, True),  # the expert's last phase is held until then
    ([0, 0, 1, 1, 0] + [0] * 10, 4, 5, False),  # success lost with the expert done: a failed attempt
    ([0] * 30, 99, 20, False),  # never: the time limit
])
def test_recording_stops_when_success_has_held(monkeypatch, successes, done_after, steps, ok):
    monkeypatch.setattr(demos, "capture_step", lambda env, rng: {"ee_pose": np.eye(4), "T_ee_c": np.eye(4)})
    got, data = demos.record_episode(_Env(map(bool, successes)), _Expert(done_after), np.random.default_rng(0), 20)
    assert (got, len(data["stage"])) == (ok, steps)


def test_relative_ee_actions_through_the_controller_reproduce_the_path(pnp_demo):
    r = execute_relative(pnp_demo, 0)
    assert r["success"] and r["success_settled"]
    assert r["max_pos_err_m"] < 0.005 and r["max_rot_err_deg"] < 2.0


def test_the_wrist_image_a_policy_gets_is_the_one_the_demo_stores(pnp_demo):
    from bench.observations import make_observer

    with demo_env(pnp_demo, 0) as (env, name, states):
        env.unwrapped.set_state_dict(states[0])
        with h5py.File(pnp_demo.h5, "r") as f:
            stored = f[name]["sid_bench/wrist/image"][0]
        got = make_observer(["wrist_rgb_small"])(env, None)["wrist_rgb_small"]
    assert stored.shape == got.shape == (128, 128, 3) and stored.dtype == got.dtype == np.uint8
    assert np.abs(stored.astype(int) - got.astype(int)).mean() < 1.0  # the same render, block-averaged alike
    assert stored.std() > 5  # a picture, not a blank


def test_recorded_object_pose_matches_its_points_and_finger_points_land_on_the_fingers(pnp_demo):
    with h5py.File(pnp_demo.h5, "r") as f:
        sb = f["traj_0/sid_bench"]
        labels = json.loads(sb["wrist"].attrs["labels"])
        t = 0
        pts = sb["wrist/points"][t].astype(np.float64)
        T_c_obj = sb["obj_in_cam"][t].astype(np.float64)
        T_ee_c, ee = sb["T_ee_c"][:].astype(np.float64), sb["ee_pose"][t].astype(np.float64)
        count = sb["wrist/count"][t]
    with demo_env(pnp_demo, 0) as (env, _, states):
        env.unwrapped.set_state_dict(states[t])
        u = env.unwrapped
        # the pick object (one rigid body): its points, put in its recorded pose's frame, lie on its model surface
        k = labels.index("object")
        assert count[k] > 100
        p_obj = (inv(T_c_obj[k]) @ np.c_[pts[k], np.ones(len(pts[k]))].T).T[:, :3]
        d, _ = cKDTree(u.model_points("object", 20000)).query(p_obj)
        assert np.median(d) < 0.002 and np.percentile(d, 95) < 0.004
        # a wrong pose does not fit: 2 cm higher, the same (mostly top-face) points are off the surface
        d_bad, _ = cKDTree(u.model_points("object", 20000) + [0, 0, 0.02]).query(p_obj)
        assert np.median(d_bad) > 0.005
        # gripper points through T^{ee}_c and the recorded EE pose land on the hand/finger meshes
        g = labels.index("gripper")
        pw = (u.base_pose() @ ee @ T_ee_c @ np.c_[pts[g], np.ones(len(pts[g]))].T).T[:, :3]
        meshes = []
        for name in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
            link = u.agent.robot.links_map[name]
            m = link.generate_mesh(lambda *_: True, "visual_test")[0].copy()
            m.apply_transform(pose_to_matrix(link.pose))
            meshes.append(m)
        d, _ = cKDTree(trimesh.util.concatenate(meshes).sample(60000)).query(pw)
        assert np.percentile(d, 95) < 0.004


def test_reader_windows_and_stored_stats(pnp_demo):
    w = DemoWindows(pnp_demo, ["wrist/points", "gripper_width", "ee_pose"], action_form="relative", n_obs=2, horizon=8)
    with h5py.File(pnp_demo.h5, "r") as f:
        T = f["traj_0/actions"].shape[0]
        term = f["traj_0/sid_bench/terminate"][:]
    assert len(w) == T
    first, last = w[0], w[T - 1]
    assert first["obs"]["wrist/points"].shape == (2, 3, 256, 3)
    assert np.array_equal(first["obs"]["ee_pose"][0].numpy(), first["obs"]["ee_pose"][1].numpy())  # history padded
    assert first["action"].shape == (8, 11) and not first["pad"].any()
    assert last["pad"].sum() == 7
    assert term.sum() == 3 and term[-1]  # three stages, the last ends the demo
    stats = list(pnp_demo.path.glob("stats-*.json"))
    assert len(stats) == 1 and len(json.loads(stats[0].read_text())["action"]["mean"]) == 11


def test_check_reports_a_truncated_or_incomplete_file(pnp_demo, tmp_path):
    assert check_demo_file(pnp_demo.h5)["episodes"] == 1
    bad = tmp_path / "cut.h5"
    bad.write_bytes(pnp_demo.h5.read_bytes()[:50_000])
    (tmp_path / "cut.json").write_text(pnp_demo.h5.with_suffix(".json").read_text())
    with pytest.raises(DemoError, match="truncated"):
        check_demo_file(bad)
    with pytest.raises(DemoError, match="missing"):
        lonely = tmp_path / "lonely.h5"
        lonely.write_bytes(b"")
        check_demo_file(lonely)
    r = subprocess.run([sys.executable, "-m", "bench.cli", "demos", "--check", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "truncated" in r.stderr


def test_running_stats_equal_the_stats_of_the_concatenation():
    """The reader's normalisation stats, computed one episode at a time, match the all-at-once ones."""
    from bench.dataset import _running_stats

    rng = np.random.default_rng(0)
    eps = [rng.normal(3, 2, size=(int(rng.integers(5, 30)), 11)) for _ in range(7)]
    x = np.concatenate(eps)
    st = _running_stats(eps)
    assert np.allclose(st["mean"], x.mean(0)) and np.allclose(st["std"], x.std(0))
    assert np.array_equal(st["min"], x.min(0)) and np.array_equal(st["max"], x.max(0))
    imgs = [rng.integers(0, 255, size=(4, 8, 8, 3)).astype(np.uint8) for _ in range(3)]  # per channel
    xi = np.concatenate([i.reshape(-1, 3).astype(np.float64) for i in imgs])
    si = _running_stats(imgs)
    assert len(si["mean"]) == 3 and np.allclose(si["mean"], xi.mean(0)) and np.allclose(si["std"], xi.std(0))


def test_a_task_demo_id_hashes_its_own_scene_and_what_it_imports():
    from bench.demos import demo_code_paths

    hang = demo_code_paths("hang_cup")
    assert {"tasks/envs/hang_cup.py", "tasks/base.py", "tasks/robot.py", "bench/demos.py", "bench/observations.py",
            "tasks/perception.py"} <= set(hang)
    assert "tasks/envs/pnp_box.py" not in hang and "tasks/envs/pour_water.py" not in hang
    assert "tasks/envs/pnp_box.py" in demo_code_paths("multi_pnp_box")  # it builds on pnp_box's phases


def test_the_demo_code_version_follows_code_not_comments():
    from bench.demos import source_digest

    src = 'def f(x):\n    """Double it."""\n    return 2 * x  # twice\n'
    assert source_digest(src) == source_digest('def f(x):\n    """Twice x (see docs)."""\n    # why\n    return 2 * x\n')
    assert source_digest(src) == source_digest("def f(x):\n    return 2 * x\n")
    assert source_digest(src) != source_digest('def f(x):\n    """Double it."""\n    return 3 * x\n')
    assert source_digest(src) != source_digest('def f(x):\n    """Double it."""\n    return 2 * x\nY = 1\n')
