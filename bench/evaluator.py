"""The evaluator: runs methods on (task, setting) cells through the one episode loop and writes a
record per finished episode (docs/design.md §9–§10).

- Streams follow the paper's rule (docs/design.md §6): a method runs the streams of the setting it
  declares in ``eval_streams``; episode i of a stream has the same seed, hence the same initial
  state and disturbance, for every method.
- Records go to ``<results>/runs/<task>_<setting>_seed<S>_<profile>/episodes.jsonl``; a rerun skips
  the keys already there (resume). A run manifest per invocation sits beside it in ``manifests/``.
- ``workers > 1`` runs episodes in that many processes; every episode depends only on its seed
  (the env rebuilds its scene at each reset; the policy is seeded from the episode seed), so the
  records equal those of ``workers = 1``.
"""

from __future__ import annotations

import datetime as dt
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from bench.atomic import write_json_atomic
from bench.contract import EpisodeContext, Profile, method_hash
from bench.env_config import env_config, env_hash
from bench.records import KEY_FIELDS, RecordWriter, done_keys, read_records, record_key
from bench.seeding import episode_seed

REPO = Path(__file__).resolve().parents[1]
NO_DEMOS = "none"
DEMO_SEED = 0  # demos come from their own seed stream ("demos-<placement>"), disjoint from every episode stream


def demo_workers() -> int:
    """Processes for recording a demo set (the same set with any count): one per core, at most 4.
    Measured on 2 cores: pnp_box's 100 demos in 23.0 min with 1, 14.6 min with 2 (results/demos)."""
    return max(1, min(4, os.cpu_count() or 1))


class EvaluationError(Exception):
    """A run cannot start (bad method, missing demos); the message is one line for the user."""


PUBLISHED_RESULTS = "results"  # the committed records and tables (docs/records_and_tables.md)
USER_RESULTS = "outputs"  # where a user's own runs go unless asked otherwise (git-ignored)


def results_dir(arg: str | None = None, published: bool = False) -> Path:
    """``--results`` if given, else ``$SID_BENCH_RESULTS``, else ``results/`` for readers of the
    published records (``bench tables``, ``bench plan``) and ``outputs/`` for writers (``bench
    run``): a user's runs never append to the published records unless asked with
    ``--results results``."""
    return Path(arg or os.environ.get("SID_BENCH_RESULTS") or (PUBLISHED_RESULTS if published else USER_RESULTS))


def default_methods(setting: str) -> list[str]:
    """What `bench run` runs without --method: the expert and every registered method of the
    setting's paper table."""
    from bench.paper import TABLE_FOR_SETTING
    from bench.registry import registered

    reg = registered()
    return ["expert", *[m for m in TABLE_FOR_SETTING[setting].numbers if m in reg]]


def streams_for(method, setting: str) -> list[str]:
    """The streams of ``setting`` that ``method`` is evaluated on (docs/design.md §6)."""
    from tasks.settings import get_setting

    streams = list(get_setting(setting).streams)
    if len(streams) == 1:
        return streams
    mine = [s for s in streams if s in method.eval_streams]
    if not mine:
        raise EvaluationError(f"method {method.name!r} declares eval_streams {tuple(method.eval_streams)}, "
                              f"none of {setting!r}'s streams {streams}")
    return mine


@lru_cache(maxsize=1)
def versions() -> dict:
    out = {"python": platform.python_version()}
    for pkg in ("sid-bench", "torch", "mani-skill", "sapien", "numpy", "gymnasium"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


@lru_cache(maxsize=1)
def git_revision() -> str:
    """Short revision of the checkout the code runs from, ``+dirty`` when its code differs from it."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True, timeout=10)
        if rev.returncode != 0:
            return "unknown"
        st = subprocess.run(["git", "status", "--porcelain", "--", "tasks", "bench", "sid", "baselines"], cwd=REPO,
                            capture_output=True, text=True, timeout=10)
        dirty = any(line[:2] != "??" for line in st.stdout.splitlines())
        return rev.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ---------------------------------------------------------------------------------------------- jobs
@dataclass(frozen=True)
class Job:
    """One episode to run: everything a worker process needs to reproduce it."""

    spec: str  # how to load the method (registered name or module:Class / /abs/file.py:Class)
    task: str
    setting: str
    stream: str
    index: int
    seed: int
    profile: Profile
    demo_set: str = NO_DEMOS
    max_steps: int | None = None
    video_dir: str | None = None


_WORKER: dict = {}  # per process: the loaded method, trained policies, and the one open env


def trained_policy(job: Job):
    """(method, policy, train seconds) for a job's method, task, profile and demo set: trained (or
    loaded from the method's cached checkpoint) once per process."""
    from bench.registry import load_method

    key = (job.spec, job.task, job.profile.name, job.demo_set)
    if key not in _WORKER.setdefault("policies", {}):
        method = load_method(job.spec)
        demos = None
        if job.demo_set != NO_DEMOS:
            from bench.demos import record_demo_set

            demos = record_demo_set(job.task, method.demos.n, method.demos.placement, DEMO_SEED,  # cached after the first
                                    workers=demo_workers())
            assert demos.id == job.demo_set, (demos.id, job.demo_set)
        t0 = time.time()
        policy = method.train(demos, job.task, job.profile)
        _WORKER["policies"][key] = (method, policy, time.time() - t0)
    return _WORKER["policies"][key]


def _env_for(job: Job):
    from bench.episode import make_env

    key = (job.task, job.setting, job.stream, job.video_dir is not None)
    if _WORKER.get("env_key") != key:
        if _WORKER.get("env") is not None:
            _WORKER["env"].close()
        _WORKER["env"] = make_env(job.task, job.setting, job.stream, render_mode="rgb_array" if job.video_dir else None)
        _WORKER["env_key"] = key
    return _WORKER["env"]


def video_stem(method: str, task: str, setting: str, stream: str, trial: int, seed: int) -> str:
    """The file stem of an episode's video (``bench run --video DIR``): the episode seed in the name
    keeps the videos of different base seeds apart (bench report html finds them by it)."""
    return f"{method}_{task}_{setting}@{stream}_{int(trial):03d}_seed{int(seed)}"


def run_job(job: Job) -> tuple[Job, dict]:
    """Run one episode; returns the job and its result as a dict (also in worker processes)."""
    import torch

    from bench.episode import run_episode
    from bench.observations import make_observer

    method, policy, _ = trained_policy(job)
    env = _env_for(job)
    ctx = EpisodeContext(job.task, job.setting, job.stream, job.index, job.seed, env, privileged=method.privileged)
    video = None
    if job.video_dir:
        video = os.path.join(job.video_dir, video_stem(method.name, job.task, job.setting, job.stream, job.index, job.seed) + ".mp4")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the same float reductions in every process (W = 1 equals W = 2)
    try:
        observe = None if tuple(method.observations) in ((), ("state",)) else make_observer(method.observations)
        r = run_episode(env, policy, ctx, max_steps=job.max_steps, video_path=video, observe=observe)
    finally:
        torch.set_num_threads(threads)
    return job, r.to_dict()


def _close_worker() -> None:
    if _WORKER.get("env") is not None:
        _WORKER["env"].close()
    _WORKER.clear()


# ---------------------------------------------------------------------------------------------- runs
@dataclass
class CellRun:
    method: object
    stream: str
    method_hash: str
    env_hash: str
    demo_set: str
    jobs: list[Job] = field(default_factory=list)  # the episodes not yet recorded
    trials: int = 0

    def key(self, task: str, setting: str, index: int, base_seed: int) -> tuple:
        """The record key (bench.records.KEY_FIELDS order) of this cell's episode ``index``."""
        seed = episode_seed(task, setting, self.stream, index, base_seed)
        return (self.method.name, task, setting, self.stream, index, seed, self.method_hash, self.env_hash, self.demo_set)


def run_dir_for(results: Path, task: str, setting: str, base_seed: int, profile: Profile) -> Path:
    return results / "runs" / f"{task}_{setting}_seed{base_seed}_{profile.name}"


def make_record(res: dict, job: Job, cell: CellRun, base_seed: int, invocation: str) -> dict:
    m = cell.method
    rec = {
        "method": m.name, "task": job.task, "setting": job.setting, "stream": job.stream, "trial": job.index,
        "seed": job.seed, "method_hash": cell.method_hash, "env_hash": cell.env_hash, "demo_set": cell.demo_set,
        "base_seed": base_seed, "profile": job.profile.name, "perception": m.perception, "privileged": bool(m.privileged),
        "success": res["success"], "stage_success": res["stage_success"], "n_stages": len(res["stage_success"]),
        "average_length": res["average_length"], "steps": res["steps"], "stage_steps": res["stage_steps"],
        "wall_s": res["wall_s"], "failure_reason": res["failure_reason"], "ik_failures": res["ik_failures"],
        "disturbance": res["disturbance"], "placement": res["placement"], "policy_stats": res["policy_stats"],
        "final_state_success": res["final_state_success"], "final_state_step": res["final_state_step"],
        "method_config": m.config(), "versions": versions(), "git_rev": git_revision(), "invocation": invocation,
        "finished_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
    assert all(k in rec for k in KEY_FIELDS)
    return rec


PRIVILEGED_OBSERVATIONS = ("state",)  # the simulator's full state: the expert's, never a learned method's


def check_contract(method) -> None:
    """Refuse a method whose declared observations its contract does not allow (docs/adding_a_method.md)."""
    asked = [o for o in method.observations if o in PRIVILEGED_OBSERVATIONS]
    if asked and not method.privileged:
        raise EvaluationError(f"method {method.name!r} asks for the privileged observation(s) {', '.join(asked)} "
                              "but is not privileged (set privileged = True only for a method that may read sim state)")


def plan_cells(methods, task: str, setting: str, trials: int, base_seed: int, profile: Profile,
               done: set[tuple], max_steps: int | None = None, video_dir: str | None = None) -> list[CellRun]:
    cells = []
    for m in methods:
        check_contract(m)
        demo_set = NO_DEMOS
        if m.demos is not None and m.demos.n > 0:
            from bench.demos import DemoError, demo_set_id

            try:
                demo_set = demo_set_id(task, m.demos.placement, m.demos.n, DEMO_SEED)
            except DemoError as e:
                raise EvaluationError(f"method {m.name!r}: {e}") from None
        for stream in streams_for(m, setting):
            cell = CellRun(m, stream, method_hash(m), env_hash(task, setting, stream, max_steps), demo_set, trials=trials)
            for i in range(trials):
                key = cell.key(task, setting, i, base_seed)
                if key not in done:
                    cell.jobs.append(Job(m.spec, task, setting, stream, i, key[5], profile, cell.demo_set, max_steps, video_dir))
            cells.append(cell)
    return cells


def evaluate(methods, task: str, setting: str, *, trials: int, base_seed: int, profile: Profile, results: Path,
             workers: int = 1, max_steps: int | None = None, video_dir: str | None = None, command: str = "",
             progress=None) -> tuple[Path, list[CellRun]]:
    """Run every method's cells; returns the run directory and the cells. Records are appended as
    episodes finish; what is already recorded is skipped."""
    run_dir = run_dir_for(results, task, setting, base_seed, profile)
    path = run_dir / "episodes.jsonl"
    existing = read_records(path)
    for p in existing.problems:
        print(f"bench: warning: {p}", file=sys.stderr)
    cells = plan_cells(methods, task, setting, trials, base_seed, profile, done_keys(existing.records), max_steps, video_dir)
    started = dt.datetime.now(dt.UTC)
    invocation = f"{started.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
    manifest_path = run_dir / "manifests" / f"{invocation}.json"
    manifest = {
        "invocation": invocation, "command": command, "task": task, "setting": setting, "profile": profile.name,
        "trials": trials, "base_seed": base_seed, "workers": workers, "max_steps": max_steps,
        "methods": {c.method.name: {"spec": c.method.spec, "config": c.method.config(), "method_hash": c.method_hash,
                                    "observations": list(c.method.observations), "perception": c.method.perception}
                    for c in cells},
        "cells": [{"method": c.method.name, "stream": c.stream, "env_hash": c.env_hash, "demo_set": c.demo_set,
                   "to_run": len(c.jobs), "already_recorded": c.trials - len(c.jobs)} for c in cells],
        "env_configs": {c.stream: env_config(task, setting, c.stream, max_steps) for c in cells},
        "versions": versions(), "git_rev": git_revision(), "started_utc": started.isoformat(timespec="seconds"),
        "ended_utc": None, "episodes_recorded": 0, "train_s": {},
    }
    write_json_atomic(manifest_path, manifest)
    jobs = [j for c in cells for j in c.jobs]
    cell_of = {(c.method.spec, c.stream): c for c in cells}
    for c in cells:  # train (or load the cached checkpoint) once here, before any worker starts
        if c.jobs:
            manifest["train_s"][c.method.name] = round(trained_policy(c.jobs[0])[2], 2)
    n_done = 0
    with RecordWriter(path) as writer:
        if workers <= 1 or len(jobs) <= 1:
            results_iter = (run_job(j) for j in jobs)
            pool = None
        else:
            pool = mp.get_context("spawn").Pool(min(workers, len(jobs)))
            results_iter = pool.imap_unordered(run_job, jobs, chunksize=1)
        try:
            for job, res in results_iter:
                cell = cell_of[(job.spec, job.stream)]
                writer.append(make_record(res, job, cell, base_seed, invocation))
                n_done += 1
                if progress:
                    progress(cell, res)
        finally:
            if pool is not None:
                pool.terminate()
                pool.join()
            _close_worker()
    manifest["ended_utc"] = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    manifest["episodes_recorded"] = n_done
    write_json_atomic(manifest_path, manifest)
    return run_dir, cells


def cell_records(path: Path, cell: CellRun, task: str, setting: str, trials: int, base_seed: int) -> list[dict]:
    """The records of a cell's trials 0..trials-1 (this run's and earlier ones'), in trial order."""
    want = {cell.key(task, setting, i, base_seed) for i in range(trials)}
    recs = {record_key(r): r for r in read_records(path).records if record_key(r) in want}
    return sorted(recs.values(), key=lambda r: r["trial"])
