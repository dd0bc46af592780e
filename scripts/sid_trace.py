"""Trace one SID episode step by step: what the controller decided and where the robot was.

    .venv/bin/python scripts/sid_trace.py --task pnp_box --setting ood --index 0 [--seed 0]
                                          [--method sid-closed] [--profile paper]

Runs episode ``index`` of (task, setting, the method's stream, base seed) exactly as ``bench run``
does (same episode seed, same checkpoint: it must exist or it is trained first) and prints one line
whenever the controller's (stage, mode) changes or the policy is queried: the step, the stage and
mode, p_ID, the env's stage flags, the TCP position, the joint positions of the scene's articulated
objects, the executed part of the chunk's termination and gripper dimensions, and the ground-truth
distance (σ units) from the stage target's object-in-camera pose to its nearest demo approach state:
how far from the demos the policy was asked to act. Ends with the controller's stats (routes, field
calls, handovers). A debugging tool: it reads privileged state for the printout only; nothing it
prints reaches the method.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    from bench.cli import _quiet_maniskill

    _quiet_maniskill()
    from bench.contract import EpisodeContext, get_profile
    from bench.demos import demo_set_id
    from bench.evaluator import DEMO_SEED, Job, _env_for, streams_for, trained_policy
    from bench.observations import make_observer
    from bench.registry import load_method
    from bench.seeding import episode_seed
    from sid.data import GRIPPER_DIM, TERM_DIM
    from sid.se3 import nearest

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", required=True)
    ap.add_argument("--setting", default="ood")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="base seed")
    ap.add_argument("--method", default="sid-closed")
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args()

    method = load_method(args.method)
    if not hasattr(method, "closed"):
        print(f"error: {args.method!r} is not a SID method", file=sys.stderr)
        return 2
    stream = streams_for(method, args.setting)[0]
    seed = episode_seed(args.task, args.setting, stream, args.index, args.seed)
    job = Job(method.spec, args.task, args.setting, stream, args.index, seed, get_profile(args.profile),
              demo_set_id(args.task, method.demos.placement, method.demos.n, DEMO_SEED))
    _, policy, _ = trained_policy(job)
    env = _env_for(job)
    u = env.unwrapped
    observe = make_observer(method.observations)
    torch.set_num_threads(1)
    raw, info = env.reset(seed=seed, options={"episode_index": args.index})
    torch.manual_seed(seed)
    policy.reset(EpisodeContext(args.task, args.setting, stream, args.index, seed, env))
    ctrl, meta = policy.ctrl, policy.model.meta
    cfg = policy.cfg
    last: dict = {}
    chunk_fn, id_fn = ctrl.policy_fn, ctrl.id_fn

    def traced_chunk(c, width, stage, progress):
        a = chunk_fn(c, width, stage, progress)
        last["chunk"], last["progress"] = a, progress
        return a

    def traced_id(c, width, stage, progress):
        last["p_id"] = id_fn(c, width, stage, progress)
        return last["p_id"]

    ctrl.policy_fn, ctrl.id_fn = traced_chunk, traced_id
    print(f"{args.method} {args.task} {args.setting}@{stream} index {args.index} seed {seed} (base {args.seed})")
    arts = {k: a for k, a in u.scene.articulations.items() if a is not u.agent.robot}
    prev = None
    for t in range(u.max_steps):
        obs = observe(env, raw)
        out = ctrl.act(obs)
        raw, _, _, _, info = env.step(np.asarray(out["action"], np.float32))
        flags = "".join(str(int(f)) for f in info["stage_success"][0].cpu().numpy())
        state = (ctrl.stage, ctrl.mode)
        if state != prev or "chunk" in last:
            line = f"{t:4d} stage {ctrl.stage} {ctrl.mode:8s} flags {flags} tcp {np.round(obs['proprio']['ee_pose'][:3, 3], 3)}"
            for name, art in arts.items():  # the scene's articulated objects (drawers, the box's flap)
                line += f" {name} q {np.round(art.get_qpos()[0].cpu().numpy(), 2).tolist()}"
            if "p_id" in last:
                line += f" p_ID {last.pop('p_id'):.2f}"
            if "chunk" in last:
                a = last.pop("chunk")[: cfg.n_exec]
                line += f" term {np.round(a[:, TERM_DIM], 2).tolist()} grip {np.round(a[:, GRIPPER_DIM], 1).tolist()}"
                s = min(ctrl.stage, len(meta["stage_keys"]) - 1)
                x = np.asarray(obs["object_poses"]["objects"][meta["stage_keys"][s]])
                j, d = nearest(x, np.asarray(meta["X_demo"][s]), cfg.sigma_p, cfg.sigma_r, meta["symmetries"][s])
                line += f" GT d(x, X_demo) {d:.2f}σ (state {j})"
            print(line, flush=True)
        prev = state
        if out["terminate"] or bool(info["success"][0]):
            break
    print(f"end at step {t}: success {bool(info['success'][0])}")
    print(ctrl.stats.to_dict())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
