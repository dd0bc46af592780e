"""The one episode loop every method runs through (the evaluator wraps it, never forks it).

``make_env`` builds a task's env for a (setting, stream) with the setting's clutter and
disturbances; ``run_episode`` resets it to the episode's seed, steps a policy until the task
succeeds, the policy terminates, the step budget runs out or the episode fails (physics blow-up,
object off the table, policy exception), and returns an :class:`EpisodeResult`.

An episode succeeds when the task is done (bench/scoring.py): the task's final check holds, in
whatever order its stages were reached — or, for a task whose definition includes the order
(``success_in_order``), once every stage is credited in order and the final check holds. Stages are
credited in order (docs/design.md §5: CALVIN's consecutive stages; stage k only at a step where
stages < k already are), which gives per-stage success and Average Length; ``in_order_success`` and
``final_state_step`` (the first step the final check held) are recorded beside the headline.

A policy has ``reset(episode: EpisodeContext)`` and ``act(obs) -> action | dict``; the dict form
may carry ``action`` (one action or an (H, d) chunk executed in order) and ``terminate``.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import tasks
from bench.atomic import atomic_path
from bench.contract import EpisodeContext
from bench.scoring import FINAL_STATE, IN_ORDER, scoring_for
from tasks.disturbances import DisturbanceWrapper
from tasks.settings import get_setting

__all__ = ["EpisodeContext", "EpisodeResult", "make_env", "run_episode"]

DROP_Z = -0.10  # an object key below this height has left the table


@dataclass
class EpisodeResult:
    task: str
    setting: str
    stream: str
    index: int
    seed: int
    success: bool
    stage_success: list[bool]
    average_length: int
    steps: int
    wall_s: float
    failure_reason: str | None
    ik_failures: int
    disturbance: dict | None = None
    stage_steps: list[int | None] = field(default_factory=list)  # step at which each stage first succeeded
    placement: dict | None = None
    policy_stats: dict | None = None  # the policy's own episode_stats(), if it has them
    final_state_step: int | None = None  # first step at which the task's final check held, in any stage order
    in_order_success: bool = False  # every stage credited in order and the final check held
    scoring: str = FINAL_STATE  # how ``success`` was decided (bench/scoring.py)

    @property
    def final_state_success(self) -> bool:
        return self.final_state_step is not None

    def to_dict(self) -> dict:
        return {**asdict(self), "final_state_success": self.final_state_success}


def make_env(task: str, setting: str, stream: str | None = None, render_mode: str | None = None,
             **env_kwargs) -> gym.Env:
    info = tasks.get_task(task)
    s = get_setting(setting)
    stream = stream or next(iter(s.streams))
    if stream not in s.streams:
        raise KeyError(f"setting {setting!r} has streams {list(s.streams)}, not {stream!r}")
    env = gym.make(info.env_id, placement=s.streams[stream], clutter=s.clutter, render_mode=render_mode,
                   **env_kwargs)
    if s.disturbances:
        env = DisturbanceWrapper(env)
    return env


def run_episode(env: gym.Env, policy, ctx: EpisodeContext, max_steps: int | None = None,
                video_path: str | Path | None = None, observe=None) -> EpisodeResult:
    """``observe(env, obs) -> obs`` turns the env's observation into what the policy reads
    (bench.observations); it runs only when the policy is asked for an action."""
    u = env.unwrapped
    max_steps = int(max_steps or u.max_steps)
    t0 = time.time()
    raw, info = env.reset(seed=ctx.seed, options={"episode_index": ctx.index})
    torch.manual_seed(ctx.seed)  # policies sampling with torch's global generator stay reproducible
    n_stages = len(u.stages)
    progress, stage_steps = 0, [None] * n_stages
    frames = [] if video_path else None
    failure, success, steps, final_step, in_order = None, False, 0, None, False
    scoring = scoring_for(ctx.task)
    try:
        policy.reset(ctx)
    except Exception as e:  # noqa: BLE001 — a policy's failure is the episode's result, not a crash
        failure = _policy_error(e)
    queue: list[np.ndarray] = []
    terminate = False
    while failure is None and steps < max_steps:
        if not queue:
            if terminate:
                failure = "terminated"
                break
            try:
                out = policy.act(observe(env, raw) if observe else raw)
            except Exception as e:  # noqa: BLE001
                failure = _policy_error(e)
                break
            action, terminate = (out.get("action"), bool(out.get("terminate", False))) if isinstance(out, dict) else (out, False)
            if action is None:
                failure = "terminated" if terminate else "policy_error: no action"
                break
            action = np.asarray(action, dtype=np.float32)
            queue = list(action) if action.ndim == 2 else [action]
        raw, _, _, _, info = env.step(queue.pop(0))
        steps += 1
        if frames is not None:
            frame = env.render()
            frames.append(frame[0].cpu().numpy() if torch.is_tensor(frame) else np.asarray(frame))
        flags = info["stage_success"][0].cpu().numpy()
        while progress < n_stages and flags[progress]:
            stage_steps[progress] = steps
            progress += 1
        if not _physics_ok(u):
            failure = "physics_unstable"
            break
        if _dropped(u):
            failure = "object_dropped"
            break
        final = bool(info["success"][0])
        if final and final_step is None:
            final_step = steps
        in_order = in_order or (progress == n_stages and final)
        if in_order if scoring == IN_ORDER else final:
            success = True
            break
    if failure is None and not success:
        failure = "timeout"
    if frames:
        _write_video(video_path, frames)
    dist = info.get("disturbance") if isinstance(info, dict) else None
    stats = None
    if hasattr(policy, "episode_stats"):
        try:
            stats = dict(policy.episode_stats())
        except Exception as e:  # noqa: BLE001
            stats = {"error": _policy_error(e)}
    return EpisodeResult(
        task=ctx.task, setting=ctx.setting, stream=ctx.stream, index=ctx.index, seed=ctx.seed,
        success=success, stage_success=[s is not None for s in stage_steps], average_length=progress,
        steps=steps, wall_s=round(time.time() - t0, 3), failure_reason=None if success else failure,
        ik_failures=int(u.agent.ik_failures), disturbance=dist, stage_steps=stage_steps,
        placement={k: [round(float(x), 4) for x in v] for k, v in u.placement.objects.items()},
        policy_stats=stats, final_state_step=final_step, in_order_success=in_order, scoring=scoring,
    )


def _policy_error(e: Exception) -> str:
    last = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
    where = f" ({Path(last.filename).name}:{last.lineno})" if last else ""
    return f"policy_error: {type(e).__name__}: {e}{where}"[:300]


def _physics_ok(u) -> bool:
    for key in u.object_keys:
        T = u.object_pose(key)
        if not np.all(np.isfinite(T)) or np.abs(T[:3, 3]).max() > 10:
            return False
    return bool(torch.isfinite(u.agent.robot.get_qpos()).all())


def _dropped(u) -> bool:
    return any(u.object_pose(k)[2, 3] < DROP_Z for k in u.object_keys)


def _write_video(path, frames) -> None:
    import imageio

    with atomic_path(path, keep_suffix=True) as tmp:
        imageio.mimsave(tmp, frames, fps=20, macro_block_size=1)
