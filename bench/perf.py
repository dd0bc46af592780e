"""``bench perf``: the performance probe (docs/design.md §3; issue 2 item 6).

Measures in one run, on this machine:
- physics-only control steps/s (no rendering; the expert's actions on pnp_box),
- one wrist-camera segmented point-cloud capture (update_render + capture + position/segmentation
  download + back-projection to a camera-frame cloud), ms: the median over 8 states of a pnp_box expert
  episode and the slowest of them, after a warm-up (the first capture in a
  process compiles shaders, ≈ 6 s), and the labelled cloud a method gets (``wrist_cloud``), ms,
- one global-camera RGB capture, ms,
- one demo frame as `bench demos` records it (wrist cloud, global image and cloud, poses), ms,
- an expert episode's wall time per task, physics only and with a wrist capture every 8 steps, and
  the ratio "steps/s with a capture every 8 steps / physics only".
"""

from __future__ import annotations

import json
import time

import numpy as np

from tasks.perception import GLOBAL, WRIST, capture

CAPTURE_EVERY = 8
STATES = 8  # states along the pnp_box expert episode at which the wrist capture is timed


def wrist_capture(u) -> dict:
    return capture(u, WRIST, rgb=True)


def global_capture(u) -> dict:
    return capture(u, GLOBAL, rgb=True)


def _time(fn, n: int) -> float:
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n


def expert_episode(task: str, seed: int, capture_every: int | None) -> tuple[int, float, bool]:
    import gymnasium as gym

    import tasks

    info = tasks.get_task(task)
    env = gym.make(info.env_id, placement="id")
    env.reset(seed=seed)
    u = env.unwrapped
    wrist_capture(u)  # warm-up (shader compile) outside the timing
    env.reset(seed=seed)
    ex = info.make_expert(env)
    t = time.perf_counter()
    steps, success = 0, False
    for steps in range(1, info.env_cls.max_steps + 1):
        if capture_every and steps % capture_every == 0:
            wrist_capture(u)
        _, _, _, _, inf = env.step(ex.act())
        if bool(inf["success"][0]) or ex.done:
            success = bool(inf["success"][0])
            break
    wall = time.perf_counter() - t
    env.close()
    return steps, wall, success


def main(args) -> int:
    import gymnasium as gym

    import tasks

    out: dict = {}
    env = gym.make("SID-PnPBox-v0", placement="id")
    env.reset(seed=0)
    u = env.unwrapped
    ex = tasks.get_task("pnp_box").make_expert(env)
    actions = []
    for _ in range(200):
        a = ex.act()
        actions.append(a)
        env.step(a)
    env.reset(seed=0)
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    out["physics_steps_per_s"] = round(len(actions) / (time.perf_counter() - t), 1)
    t = time.perf_counter()
    wrist_capture(u)
    out["first_capture_s"] = round(time.perf_counter() - t, 2)
    for _ in range(3):
        wrist_capture(u)
    # A capture's cost depends on what fills the view: time it at STATES states along the episode
    # (replayed from the reset) and report the median and the slowest state.
    env.reset(seed=0)
    per_state = []
    for i, a in enumerate(actions, 1):
        env.step(a)
        if i % (len(actions) // STATES) == 0:
            per_state.append(1000 * _time(lambda: wrist_capture(u), 10))
    out["wrist_capture_ms"] = round(float(np.median(per_state)), 2)
    out["wrist_capture_ms_max"] = round(max(per_state), 2)
    out["wrist_capture_states"] = len(per_state)
    global_capture(u)
    out["global_capture_ms"] = round(1000 * _time(lambda: global_capture(u), 30), 2)
    out["wrist_points"] = int(len(wrist_capture(u)["points"]))
    from bench.observations import observe_wrist_cloud

    # what a method gets: the capture plus a label (object key / gripper) per point, T^ee_c, grasp
    out["wrist_cloud_ms"] = round(1000 * _time(lambda: observe_wrist_cloud(env, None), 30), 2)
    from bench.demos import capture_step

    rng = np.random.default_rng(0)
    capture_step(env, rng)
    out["demo_frame_ms"] = round(1000 * _time(lambda: capture_step(env, rng), 20), 2)
    env.close()
    per_task = {}
    for task in args.task or list(tasks.TASKS):
        steps, wall, ok = expert_episode(task, 0, None)
        steps_c, wall_c, ok_c = expert_episode(task, 0, CAPTURE_EVERY)
        per_task[task] = {
            "expert_steps": steps, "expert_wall_s": round(wall, 2), "success": ok,
            "steps_per_s_physics": round(steps / wall, 1),
            f"steps_per_s_capture_every_{CAPTURE_EVERY}": round(steps_c / wall_c, 1),
            "ratio": round((steps_c / wall_c) / (steps / wall), 3),
        }
    out["tasks"] = per_task
    if getattr(args, "json", False):
        print(json.dumps(out))
    else:
        print(f"physics only: {out['physics_steps_per_s']} control steps/s (pnp_box, expert actions)")
        print(f"wrist segmented point-cloud capture: {out['wrist_capture_ms']} ms median over {out['wrist_capture_states']} "
              f"states of an expert episode, {out['wrist_capture_ms_max']} ms at the slowest ({out['wrist_points']} "
              f"points; first capture in the process {out['first_capture_s']} s)")
        print(f"labelled wrist cloud (bench.observations wrist_cloud: the capture + labels): {out['wrist_cloud_ms']} ms")
        print(f"global RGB capture: {out['global_capture_ms']} ms")
        print(f"one demo frame (bench.demos.capture_step: wrist cloud + global image/cloud + poses): {out['demo_frame_ms']} ms")
        for task, r in per_task.items():
            print(f"{task:14s} expert episode {r['expert_steps']} steps, {r['expert_wall_s']} s physics only; "
                  f"steps/s {r['steps_per_s_physics']} → {r[f'steps_per_s_capture_every_{CAPTURE_EVERY}']} with a wrist "
                  f"capture every {CAPTURE_EVERY} steps (ratio {r['ratio']})")
    return 0
