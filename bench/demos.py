"""Demonstrations: successful scripted-expert episodes recorded into ManiSkill trajectory files
(docs/design.md §4, §6; SID paper §III-A, Appendix B).

A demo set is ``<cache>/demos/<task>/<id>/trajectory.{h5,json}`` plus ``meta.json``. The ``.h5`` /
``.json`` pair is ManiSkill's own format, written by ManiSkill's ``RecordEpisode`` (actions, env
states, success), with the env id in gymnasium's importable ``module:EnvId`` form, so ManiSkill's
replay tool replays it with a plain command::

    python -m mani_skill.trajectory.replay_trajectory --traj-path <dir>/trajectory.h5 --use-first-env-state

Each ``traj_<i>`` group also holds a ``sid_bench`` group with what the methods need at every
control step t (the observation before action t), so no method re-renders a demo:

- ``wrist/points`` (T, S, P, 3) float16, ``wrist/rgb`` (T, S, P, 3) uint8, ``wrist/count`` (T, S):
  the wrist camera's cloud in its OpenCV frame, from the wrist camera alone, per segment
  S = (object keys..., gripper) resampled to P points (``count`` = points visible before
  resampling; 0 → the segment is not in view and its points are zeros); ``wrist/grasped`` (T,)
  index of the grasped key or −1. Attribute ``labels``: the segment names. ``wrist/image``
  (T, 128, 128, 3) uint8: the wrist camera's RGB image, block-averaged from its 384² (for image
  policies: ACT).
- ``T_ee_c`` (4, 4): the hand–eye transform T^{ee}_c (docs/design.md §3), constant per episode.
- ``obj_in_cam`` (T, K, 4, 4): ground-truth T^c_obj of every object key (camera = wrist, OpenCV).
- ``ee_pose`` (T, 4, 4): the TCP pose in the robot base (measured); ``qpos`` (T, 9);
  ``gripper_width`` (T,) m.
- ``global/rgb`` (T, H, W, 3) uint8 and ``global/points`` / ``global/colors`` (T, N, 3): the global
  camera's image and its cloud in the world frame cropped to the workspace (N points resampled).
- ``stage`` (T,), ``kind`` (T,) (0 approach, 1 interact, 2 return: the expert's labels),
  ``approach`` (T,) bool: the expert's approach segments (return-to-look excluded).
- Actions in three forms: ManiSkill's ``actions`` (T, 7) (the ``pd_ee_pose`` action executed);
  ``rel_action`` (T, 4, 4) = T^{ee_t}_{ee_{t+1}} with ee_t the *measured* TCP pose at t and
  ee_{t+1} the *commanded* target of step t (so executing ``ee_pose(t) · rel_action[t]`` as the
  absolute target reproduces the expert's command), with ``gripper_cmd`` (T,); ``terminate``
  (T,) bool, true at each stage's last step before the return to the look pose.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from bench.contract import DemoRequest, cache_dir, config_hash

FORMAT_VERSION = 2  # 2: wrist/image added
WRIST_POINTS = 256  # per segment (object key or gripper)
GLOBAL_POINTS = 1024  # DP3 samples 512–1024 points per frame (Ze et al. 2024, official config); we keep 1024
KINDS = ("approach", "interact", "return")
PLACEMENTS = {"id": "id", "ood": "ood", "any": "workspace"}
TRAJ_NAME = "trajectory"


class DemoError(Exception):
    """A demo file or request is bad; the message says what is wrong in one line."""


@dataclass(frozen=True)
class DemoSet:
    id: str
    task: str
    path: Path  # the set's directory

    @property
    def h5(self) -> Path:
        return self.path / f"{TRAJ_NAME}.h5"

    @property
    def meta(self) -> dict:
        return json.loads((self.path / "meta.json").read_text())


_TASKS_IMPORT = re.compile(r"^\s*(?:from\s+(tasks(?:\.\w+)+)\s+import|import\s+(tasks(?:\.\w+)+))", re.M)


def demo_code_paths(task: str) -> list[str]:
    """The files a task's demos are made from: the task's own module, what it imports from tasks/
    (transitively: base, robot, expert, …; multi_pnp_box also pnp_box), tasks/__init__.py, this
    module and bench/observations.py (what a step captures) with what they import from tasks/.
    Another task's module is not among them unless imported, so fixing one scene leaves the other
    tasks' demos (and checkpoints) valid."""
    import tasks

    repo = Path(__file__).resolve().parents[1]
    module = tasks.get_task(task).env_cls.__module__.replace(".", "/")
    todo, found = [f"{module}.py", "tasks/__init__.py", "bench/demos.py", "bench/observations.py"], set()
    while todo:
        path = todo.pop()
        if path in found or not (repo / path).is_file():
            continue
        found.add(path)
        todo += [(a or b).replace(".", "/") + ".py" for a, b in _TASKS_IMPORT.findall((repo / path).read_text())]
    return sorted(found)


def source_digest(source: str) -> str:
    """A hash of what a Python source *does*: its syntax tree without docstrings (comments are not
    in the tree), so editing a comment or a docstring leaves it unchanged and any code edit moves it."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha1(ast.dump(tree, include_attributes=False).encode()).hexdigest()


def code_version(task: str) -> str:
    """One hash of the code of ``demo_code_paths(task)``, each file by :func:`source_digest`: demos
    are re-recorded (a new demo-set id) when that code changes, not when its comments do."""
    repo = Path(__file__).resolve().parents[1]
    digests = " ".join(f"{p}:{source_digest((repo / p).read_text())}" for p in demo_code_paths(task))
    return hashlib.sha1(digests.encode()).hexdigest()[:12]


def demo_set_id(task: str, placement: str, n: int, seed: int) -> str:
    from bench.env_config import env_hash

    if placement not in PLACEMENTS:
        raise DemoError(f"unknown placement {placement!r}; choose from {', '.join(PLACEMENTS)}")
    return config_hash({"task": task, "placement": placement, "n": n, "seed": seed, "format": FORMAT_VERSION,
                        "env": env_hash(task, "id", "id"), "code": code_version(task)})


def demo_root() -> Path:
    return cache_dir() / "demos"


def find_demo_set(task: str, request: DemoRequest, seed: int = 0) -> DemoSet | None:
    sid = demo_set_id(task, request.placement, request.n, seed)
    d = demo_root() / task / sid
    return DemoSet(sid, task, d) if (d / "meta.json").exists() else None


# ---------------------------------------------------------------------------------------------- recording
def _resample(n_out: int, n_in: int, rng: np.random.Generator) -> np.ndarray:
    return rng.choice(n_in, n_out, replace=n_in < n_out)


def capture_step(env, rng: np.random.Generator) -> dict:
    """Everything ``sid_bench`` stores for the current state (see the module docstring)."""
    from bench.observations import WRIST_IMAGE_SIZE, downsample, global_view, observe_proprio, wrist_cloud
    from tasks.perception import WRIST, capture, object_in_camera

    u = env.unwrapped
    cap = capture(env, WRIST, rgb=True)
    wc = wrist_cloud(env, cap)
    S = len(wc["labels"])
    pts = np.zeros((S, WRIST_POINTS, 3), np.float16)
    rgb = np.zeros((S, WRIST_POINTS, 3), np.uint8)
    count = np.zeros(S, np.int32)
    for s in range(S):
        idx = np.flatnonzero(wc["label"] == s)
        count[s] = len(idx)
        if len(idx):
            pick = idx[_resample(WRIST_POINTS, len(idx), rng)]
            pts[s], rgb[s] = wc["points"][pick], wc["rgb"][pick]
    gv = global_view(env)
    g_pick = _resample(GLOBAL_POINTS, len(gv["points"]), rng) if len(gv["points"]) else np.zeros(GLOBAL_POINTS, int)
    pro = observe_proprio(env, None)
    return {
        "wrist/points": pts, "wrist/rgb": rgb, "wrist/count": count,
        "wrist/image": downsample(cap["image"], WRIST_IMAGE_SIZE),
        "wrist/grasped": np.int8(wc["labels"].index(wc["grasped"]) if wc["grasped"] else -1),
        "T_ee_c": wc["T_ee_c"],
        "obj_in_cam": np.stack([object_in_camera(env, k) for k in u.object_keys]).astype(np.float32),
        "ee_pose": pro["ee_pose"], "qpos": pro["qpos"], "gripper_width": np.float32(pro["gripper_width"]),
        "global/rgb": gv["image"],
        "global/points": gv["points"][g_pick].astype(np.float16) if len(gv["points"]) else np.zeros((GLOBAL_POINTS, 3), np.float16),
        "global/colors": gv["rgb"][g_pick] if len(gv["points"]) else np.zeros((GLOBAL_POINTS, 3), np.uint8),
    }


def _stage_ends(stage: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """Termination flags: true at each stage's last non-return step."""
    term = np.zeros(len(stage), bool)
    for s in np.unique(stage):
        idx = np.flatnonzero((stage == s) & (kind != KINDS.index("return")))
        if len(idx):
            term[idx[-1]] = True
    return term


# A demo ends once the task's success has held for this many steps in a row (0.25 s at 20 Hz), not
# at its first successful step: success thresholds on a settling quantity (hang_cup's mug "still",
# ≤ 1.5 cm/s, is first met at a swing's turning point; pour_water's water fraction at the 0.6
# threshold) made the first success marginal, so ManiSkill's replay tool, which checks success at
# the last step, replayed hang_cup's 2-set 1/2 and the relative-EE execution succeeded within the
# recorded length on 8/20 (19/20 within 10 more steps; bench report demos).
SUCCESS_HOLD_STEPS = 5


def demo_over(held: int, expert_done: bool) -> bool:
    """The recording's stopping rule, given the successful steps in a row so far: success has held
    long enough, or the expert has finished its phases without a success in progress (a failure)."""
    return held >= SUCCESS_HOLD_STEPS or (expert_done and not held)


def run_expert(env, expert, max_steps: int, before_step: Callable[[dict], None]) -> tuple[bool, list[np.ndarray]]:
    """The demos' expert loop from the env's current (just reset) state: each step calls
    ``before_step(label)`` with the expert's label (to record the state before the action), then
    acts; it stops by ``demo_over`` or after ``max_steps``. Returns (success held, the actions)."""
    actions: list[np.ndarray] = []
    held = 0  # consecutive successful steps at the end
    for _ in range(max_steps):
        before_step(expert.label())
        a = expert.act()  # past its last phase the expert holds that phase's target
        actions.append(np.asarray(a, np.float32))
        _, _, _, _, info = env.step(a)
        held = held + 1 if bool(info["success"][0]) else 0
        if demo_over(held, expert.done):
            break
    return held >= SUCCESS_HOLD_STEPS, actions


def record_episode(env, expert, rng: np.random.Generator, max_steps: int) -> tuple[bool, dict]:
    """Run the expert from the env's current (just reset) state, capturing every step."""
    from tasks.geometry import action_to_ee_pose, inv

    steps: list[dict] = []
    labels: list[dict] = []

    def capture(label: dict) -> None:
        labels.append(label)
        steps.append(capture_step(env, rng))

    success, actions = run_expert(env, expert, max_steps, capture)
    T = len(steps)
    data = {k: np.stack([s[k] for s in steps]) for k in steps[0] if k != "T_ee_c"}
    data["T_ee_c"] = steps[0]["T_ee_c"]
    stage = np.array([lab["stage"] for lab in labels], np.int16)
    kind = np.array([KINDS.index(lab["kind"]) for lab in labels], np.int8)
    acts = np.stack(actions)
    data["stage"], data["kind"] = stage, kind
    data["approach"] = kind == KINDS.index("approach")
    data["rel_action"] = np.stack([inv(data["ee_pose"][t].astype(np.float64)) @ action_to_ee_pose(acts[t])
                                   for t in range(T)]).astype(np.float32)
    data["gripper_cmd"] = acts[:, -1].copy()
    data["terminate"] = _stage_ends(stage, kind)
    return success, data


def _write_sid_group(group: h5py.Group, data: dict, labels: list[str]) -> None:
    g = group.create_group("sid_bench")
    for k, v in data.items():
        comp = {"compression": "gzip", "compression_opts": 4} if np.asarray(v).ndim >= 2 and np.asarray(v).size > 4096 else {}
        g.create_dataset(k, data=v, **comp)
    g["wrist"].attrs["labels"] = json.dumps(labels)
    g.attrs["kinds"] = json.dumps(KINDS)
    g.attrs["rel_action"] = "T^{ee_t}_{target_t}: measured TCP at t to the pd_ee_pose target commanded at t (robot base)"


class _AttemptRecorder:
    """One process's env with ManiSkill's RecordEpisode writing into ``out_dir``: records attempt
    ``a`` of a demo set (episode seed from (task, placement, a, base seed) alone) and keeps it as
    the next ``traj_<i>`` if the expert succeeded."""

    def __init__(self, task: str, placement: str, seed: int, out_dir: Path):
        import gymnasium as gym
        from mani_skill.utils.wrappers import RecordEpisode

        import tasks

        self.task, self.placement, self.seed = task, placement, seed
        self.info = tasks.get_task(task)
        env = gym.make(self.info.env_id, placement=PLACEMENTS[placement])
        self.env = RecordEpisode(env, str(out_dir), trajectory_name=TRAJ_NAME, save_video=False, save_on_reset=False,
                                 record_reward=False, source_type="motionplanning",
                                 source_desc=f"sid-bench scripted expert ({task}), bench.demos")
        self.saved = 0

    def record(self, a: int) -> dict:
        from bench.seeding import episode_seed

        env, u = self.env, self.env.unwrapped
        s = episode_seed(self.task, f"demos-{self.placement}", self.placement, a, self.seed)
        env.reset(seed=s, options={"episode_index": a})
        expert = self.info.make_expert(env, replan=True)
        ok, data = record_episode(env, expert, np.random.default_rng(s), u.max_steps)
        env.flush_trajectory(save=ok)
        out = {"attempt": a, "seed": s, "ok": ok, "traj": self.saved if ok else None}
        if ok:
            _write_sid_group(env._h5_file[f"traj_{self.saved}"], data, [*u.object_keys, "gripper"])
            self.saved += 1
        return out

    def close(self) -> None:
        self.env.close()


def _attempt_worker(task: str, placement: str, seed: int, out_dir: str, jobs, results) -> None:
    """A recording process: attempts from ``jobs`` until None; each outcome (or the error) to ``results``."""
    from bench.log import quiet_maniskill

    quiet_maniskill()
    rec = _AttemptRecorder(task, placement, seed, Path(out_dir))
    try:
        while (a := jobs.get()) is not None:
            results.put({**rec.record(a), "dir": out_dir})
    except BaseException as e:  # noqa: BLE001 — reported to the parent, which raises it
        results.put({"error": f"{type(e).__name__}: {e}"})
    finally:
        rec.close()


def _max_attempts(n: int) -> int:
    return 3 * n + 10


def _settled(done: dict[int, dict], n: int) -> list[dict] | None:
    """The attempts in order up to the n-th success once all of them are known, else None."""
    prefix, ok = [], 0
    for a in range(len(done)):
        if a not in done:
            return None
        prefix.append(done[a])
        ok += int(done[a]["ok"])
        if ok == n:
            return prefix
    return None


def _record_attempts(task: str, placement: str, seed: int, n: int, tmp: Path, workers: int,
                     progress=None) -> list[dict]:
    """Attempts 0, 1, ... until n succeeded (in attempt order), in ``workers`` processes; returns
    the attempts up to the n-th success. One worker records into ``tmp`` itself; several into
    ``tmp/w<k>``, merged by the caller."""
    def fail(done):
        k = len(done)
        raise DemoError(f"{task}: the expert failed {k - sum(d['ok'] for d in done.values())} of {k} attempts; not recording")

    done: dict[int, dict] = {}
    if workers == 1:
        rec = _AttemptRecorder(task, placement, seed, tmp)
        try:
            while (got := _settled(done, n)) is None:
                if len(done) > _max_attempts(n):
                    fail(done)
                r = rec.record(len(done))
                done[r["attempt"]] = {**r, "dir": str(tmp)}
                if progress and r["ok"]:
                    progress(sum(d["ok"] for d in done.values()), n, len(done))
        finally:
            rec.close()
        return got
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # SAPIEN's renderer does not survive a fork
    jobs, results = ctx.Queue(), ctx.Queue()
    procs = [ctx.Process(target=_attempt_worker, args=(task, placement, seed, str(tmp / f"w{k}"), jobs, results), daemon=True)
             for k in range(workers)]
    for p in procs:
        p.start()
    sent = 0
    try:
        for _ in range(workers):
            jobs.put(sent)
            sent += 1
        while (got := _settled(done, n)) is None:
            r = results.get()
            if "error" in r:
                raise DemoError(f"{task}: a recording process failed: {r['error']}")
            done[r["attempt"]] = r
            if progress and r["ok"]:
                progress(min(n, sum(d["ok"] for d in done.values())), n, len(done))
            if _settled(done, n) is None:
                if len(done) > _max_attempts(n):
                    fail(done)
                jobs.put(sent)  # keep every process busy until the set is settled
                sent += 1
        return got
    finally:
        for _ in procs:
            jobs.put(None)
        for p in procs:
            p.join(timeout=600)
            if p.is_alive():
                p.kill()


def _merge_worker_files(tmp: Path, kept: list[dict]) -> None:
    """``tmp/trajectory.{h5,json}`` from the workers' files: the kept episodes as traj_0, 1, ..."""
    jsons = {}
    with h5py.File(tmp / f"{TRAJ_NAME}.h5", "w") as fd:
        for i, r in enumerate(kept):
            src = Path(r["dir"])
            if src not in jsons:
                jsons[src] = json.loads((src / f"{TRAJ_NAME}.json").read_text())
            with h5py.File(src / f"{TRAJ_NAME}.h5", "r") as fs:
                fs.copy(fs[f"traj_{r['traj']}"], fd, name=f"traj_{i}")
    episodes = []
    for i, r in enumerate(kept):
        ep = next(e for e in jsons[Path(r["dir"])]["episodes"] if e["episode_id"] == r["traj"])
        episodes.append({**ep, "episode_id": i})
    d = dict(jsons[Path(kept[0]["dir"])])
    d["episodes"] = episodes
    (tmp / f"{TRAJ_NAME}.json").write_text(json.dumps(d, indent=2))
    for src in {Path(r["dir"]) for r in kept} | set(tmp.glob("w*")):
        shutil.rmtree(src, ignore_errors=True)


def record_demo_set(task: str, n: int, placement: str = "id", seed: int = 0, progress=None, force: bool = False,
                    workers: int = 1) -> DemoSet:
    """Record ``n`` successful expert episodes (failures retried with the next seed), or return the
    existing set with the same id. Written to a temp dir and renamed: no half-written set survives.
    ``workers`` > 1 records attempts in that many processes and keeps the first ``n`` successes in
    attempt order: the same set as one process, since each episode depends on its seed alone."""
    import tasks

    info = tasks.get_task(task)
    if n < 1:
        raise DemoError("--n must be ≥ 1")
    if workers < 1:
        raise DemoError("--workers must be ≥ 1")
    sid = demo_set_id(task, placement, n, seed)
    final = demo_root() / task / sid
    if (final / "meta.json").exists() and not force:
        return DemoSet(sid, task, final)
    tmp = demo_root() / task / f".tmp-{sid}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    larger = None if force else _larger_set(task, placement, n, seed)
    if larger is not None:
        return _prefix_of(larger, n, sid, tmp, final)
    t0 = time.time()
    try:
        attempts = _record_attempts(task, placement, seed, n, tmp, workers, progress)
        kept = [a for a in attempts if a["ok"]]
        if workers > 1:
            _merge_worker_files(tmp, kept)
        _fix_json(tmp / f"{TRAJ_NAME}.json", info, sid)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    h5_size = (tmp / f"{TRAJ_NAME}.h5").stat().st_size
    meta = {"id": sid, "task": task, "env_id": info.env_id, "placement": placement, "n": n, "base_seed": seed,
            "episode_seeds": [a["seed"] for a in kept], "attempts": len(attempts),
            "failed_seeds": [a["seed"] for a in attempts if not a["ok"]], "attempt_seeds": [a["seed"] for a in attempts],
            "format": FORMAT_VERSION, "code": code_version(task), "wall_s": round(time.time() - t0, 1),
            "size_mb": round(h5_size / 2**20, 2), "wrist_points": WRIST_POINTS, "global_points": GLOBAL_POINTS,
            "workers": workers}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    return DemoSet(sid, task, final)


def _larger_set(task: str, placement: str, n: int, seed: int) -> DemoSet | None:
    """An existing set of the same task, placement, seed and code with more demos: its first n
    demos are exactly the n-demo set (same seed sequence, retries included)."""
    best = None
    for meta_path in (demo_root() / task).glob("*/meta.json"):
        m = json.loads(meta_path.read_text())
        current = m["id"] == demo_set_id(task, m["placement"], m["n"], m["base_seed"])  # same env config, code, format
        if current and (m["placement"], m["base_seed"]) == (placement, seed) and m["n"] > n and (best is None or m["n"] < best.meta["n"]):
            best = DemoSet(m["id"], task, meta_path.parent)
    return best


def _prefix_of(src: DemoSet, n: int, sid: str, tmp: Path, final: Path) -> DemoSet:
    with h5py.File(src.h5, "r") as fs, h5py.File(tmp / f"{TRAJ_NAME}.h5", "w") as fd:
        for i in range(n):
            fs.copy(fs[f"traj_{i}"], fd, name=f"traj_{i}")
    d = json.loads(src.h5.with_suffix(".json").read_text())
    d["episodes"] = d["episodes"][:n]
    d["sid_bench"]["demo_set"] = sid
    (tmp / f"{TRAJ_NAME}.json").write_text(json.dumps(d, indent=2))
    m = src.meta
    tried = m["attempt_seeds"][:m["attempt_seeds"].index(m["episode_seeds"][n - 1]) + 1]
    meta = {**m, "id": sid, "n": n, "episode_seeds": m["episode_seeds"][:n], "attempt_seeds": tried, "attempts": len(tried),
            "failed_seeds": [s for s in m["failed_seeds"] if s in tried], "derived_from": src.id,
            "size_mb": round((tmp / f"{TRAJ_NAME}.h5").stat().st_size / 2**20, 2)}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    return DemoSet(sid, src.task, final)


def _fix_json(path: Path, info, sid: str) -> None:
    """ManiSkill's replay calls gym.make(env_id): store the id as ``module:EnvId`` so it imports
    our task module itself."""
    d = json.loads(path.read_text())
    d["env_info"]["env_id"] = f"{info.env_cls.__module__}:{info.env_id}"
    d["sid_bench"] = {"demo_set": sid, "format": FORMAT_VERSION}
    path.write_text(json.dumps(d, indent=2))


# ---------------------------------------------------------------------------------------------- checking
REQUIRED = ("actions", "env_states", "success", "sid_bench")
SID_FIELDS = {"wrist/points": 4, "wrist/rgb": 4, "wrist/image": 4, "wrist/count": 2, "wrist/grasped": 1, "obj_in_cam": 4, "ee_pose": 3,
              "qpos": 2, "gripper_width": 1, "global/rgb": 4, "global/points": 3, "global/colors": 3, "stage": 1, "kind": 1,
              "approach": 1, "rel_action": 3, "gripper_cmd": 1, "terminate": 1}


def check_demo_file(path: str | Path) -> dict:
    """Validate a demo file (schema, lengths, finite values, success); raises DemoError saying
    what is wrong, else returns a summary."""
    path = Path(path)
    if path.suffix != ".h5":
        raise DemoError(f"{path}: expected a .h5 trajectory file")
    if not path.is_file():
        raise DemoError(f"{path}: no such file")
    jpath = path.with_suffix(".json")
    if not jpath.is_file():
        raise DemoError(f"{path}: its metadata {jpath.name} is missing")
    try:
        meta = json.loads(jpath.read_text())
        episodes = meta["episodes"]
        env_id = meta["env_info"]["env_id"]
    except (ValueError, KeyError) as e:
        raise DemoError(f"{jpath}: not a ManiSkill trajectory json ({type(e).__name__}: {e})") from None
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DemoError(f"{path}: not a readable HDF5 file (truncated or corrupt: {e})") from None
    total = 0
    try:
        for ep in episodes:
            name = f"traj_{ep['episode_id']}"
            if name not in f:
                raise DemoError(f"{path}: {name} listed in the json is missing from the h5")
            g = f[name]
            for k in REQUIRED:
                if k not in g:
                    raise DemoError(f"{path}: {name} lacks {k!r}")
            try:
                T = g["actions"].shape[0]
                acts = g["actions"][:]
            except (OSError, KeyError) as e:
                raise DemoError(f"{path}: {name}/actions unreadable (truncated file?): {e}") from None
            if T == 0 or not np.isfinite(acts).all():
                raise DemoError(f"{path}: {name} has no actions or non-finite ones")
            if not bool(g["success"][-1]):
                raise DemoError(f"{path}: {name} does not end in success")
            sb = g["sid_bench"]
            for k, ndim in SID_FIELDS.items():
                if k not in sb:
                    raise DemoError(f"{path}: {name}/sid_bench lacks {k!r}")
                try:
                    arr = sb[k][:]
                except OSError as e:
                    raise DemoError(f"{path}: {name}/sid_bench/{k} unreadable (truncated file?): {e}") from None
                if arr.ndim != ndim or arr.shape[0] != T:
                    raise DemoError(f"{path}: {name}/sid_bench/{k} has shape {arr.shape}, expected {ndim} dims and {T} steps")
                if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                    raise DemoError(f"{path}: {name}/sid_bench/{k} has non-finite values")
            total += T
    finally:
        f.close()
    return {"file": str(path), "env_id": env_id, "episodes": len(episodes), "steps": total}


# ---------------------------------------------------------------------------------------------- replays
SETTLE_STEPS = 10  # 0.5 s at 20 Hz


@contextmanager
def demo_env(demo: DemoSet, index: int) -> Iterator[tuple]:
    """The env of demo ``index`` (its env id and kwargs), reset as it was recorded; yields (env,
    the trajectory's h5 group name, its env states as a list of state dicts). Closed on exit."""
    import gymnasium as gym
    from mani_skill.trajectory import utils as traj_utils

    import tasks

    meta = json.loads((demo.path / f"{TRAJ_NAME}.json").read_text())
    ep = meta["episodes"][index]
    env = gym.make(tasks.get_task(demo.task).env_id,
                   **{k: v for k, v in meta["env_info"]["env_kwargs"].items() if k != "sim_backend"})
    try:
        env.reset(**ep["reset_kwargs"])
        name = f"traj_{ep['episode_id']}"
        with h5py.File(demo.h5, "r") as f:
            states = traj_utils.dict_to_list_of_dicts(f[name]["env_states"])
        yield env, name, states
    finally:
        env.close()


def execute_relative(demo: DemoSet, index: int, settle: int = SETTLE_STEPS) -> dict:
    """Execute demo ``index``'s relative EE actions through the controller from its first state
    (each target = the measured TCP pose · rel_action[t], as an egocentric policy acts) and compare
    the EE path with the recorded one. Returns the max position / rotation errors, ``success``
    within the recorded length, and ``success_settled``: also within ``settle`` more steps holding
    the last target (demos recorded before ``SUCCESS_HOLD_STEPS`` ended at their first successful
    step, right at a threshold on a settling quantity: pour_water's water fraction, hang_cup's mug
    speed; the settled count is what such a replay achieves a moment later)."""
    from tasks.geometry import ee_pose_action, inv, rotation_angle

    with demo_env(demo, index) as (env, name, states):
        env.unwrapped.set_state_dict(states[0])
        with h5py.File(demo.h5, "r") as f:
            g = f[name]
            rel = g["sid_bench/rel_action"][:].astype(np.float64)
            grip = g["sid_bench/gripper_cmd"][:]
            ref = g["sid_bench/ee_pose"][:].astype(np.float64)
        u = env.unwrapped
        dp, dr, success = 0.0, 0.0, False
        for t in range(len(rel)):
            ee = inv(u.base_pose()) @ u.tcp_pose()
            e = inv(ref[t]) @ ee
            dp = max(dp, float(np.linalg.norm(e[:3, 3])))
            dr = max(dr, float(np.degrees(rotation_angle(e[:3, :3]))))
            target = ee_pose_action(ee @ rel[t], float(grip[t]))
            _, _, _, _, inf = env.step(target)
            success = success or bool(inf["success"][0])
        settled = success
        for _ in range(settle if not success else 0):
            _, _, _, _, inf = env.step(target)
            settled = settled or bool(inf["success"][0])
        return {"index": index, "success": success, "success_settled": settled, "max_pos_err_m": dp,
                "max_rot_err_deg": dr, "steps": len(rel)}
