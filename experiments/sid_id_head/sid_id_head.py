"""Does SID's trained ID head separate rendered wrist views at ID and OOD EE offsets? And how long
does one policy query and one field query take on one CPU core? (issue 5)

    .venv/bin/python experiments/sid_id_head/sid_id_head.py --task T [--profile quick] [--episodes 4] [--every 6]
                                                            [--method sid-closed] [--near F]
                                                            [--out experiments/sid_id_head/id_head_<task>_<profile>.json]

Loads (or trains) the checkpoint of ``--method`` (a SID method: name or plugin path:Class) for the task and profile, then runs the scripted
expert on fresh ID placements (seeds 2_000_000 + i: neither the demos' nor any evaluation
stream's) and, every ``--every`` steps inside a stage's policy segment (approach and after contact
alike; frames where the stage's target is held are skipped, as in training), puts the arm
kinematically at the frame's EE pose times
- an *ID* offset: the training distribution's, ξ drawn in the ID range and scaled by the decaying
  schedule s(t) of the frame's position in its approach segment (0 after contact), and
- an *OOD* offset: one drawn from the outer range (ood_outer × the ID range),
renders the wrist camera there (a held object moves with the hand), and scores p_ID with the
policy's ID head on the clean segmentation. Reports AUROC (ID positive) per task and per stage.

``--near F`` (0 = off, no extra draws) adds, after contact only, a *near* offset: ξ drawn in the ID range
times F, a state a little off the expert's after the approach (a rollout's, not the training's: there the
positives are the demos' own frames). Reported per stage as the mean p_ID and the fraction above ε_ID —
how sharp the head is where the closed loop asks it mid-execution (SIDConfig.id_floor, experiments/id_floor/).
"""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
SEED_BASE = 2_000_000


def auroc(pos: np.ndarray, neg: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties counted half (Mann–Whitney U / n_pos n_neg)."""
    pos, neg = np.asarray(pos, float), np.asarray(neg, float)
    if not len(pos) or not len(neg):
        return float("nan")
    gt = (pos[:, None] > neg[None]).sum() + 0.5 * (pos[:, None] == neg[None]).sum()
    return float(gt / (len(pos) * len(neg)))


def _pose(xi: np.ndarray) -> np.ndarray:
    """[Δp, ω] → the EE-frame offset (Δp, Exp(ω)) as a 4×4."""
    from tasks.geometry import so3_exp

    T = np.eye(4)
    T[:3, :3] = so3_exp(np.asarray(xi[3:], dtype=np.float64))
    T[:3, 3] = xi[:3]
    return T


def id_xi(cfg, rng: np.random.Generator) -> np.ndarray:
    """One ξ = [Δp, ω] drawn in the ID range as training draws it (sid.reproject.decaying_perturbations'
    draw at its segment's first frame, where the scale is 1)."""
    from sid.reproject import decaying_perturbations
    from tasks.geometry import so3_log

    T = decaying_perturbations(2, cfg.id_max_trans, cfg.id_max_rot, rng)[0]
    return np.concatenate([T[:3, 3], so3_log(T[:3, :3])])


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    import gymnasium as gym

    import tasks
    from bench.contract import EpisodeContext, get_profile, method_hash
    from bench.demos import record_demo_set
    from bench.keyframes import detect
    from bench.observations import make_observer, observe_proprio
    from bench.registry import load_method
    from sid.data import close_steps, decay, grasp_odometry
    from sid.probe import set_tcp_kinematic
    from sid.reproject import outer_perturbations

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", required=True)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--every", type=int, default=6)
    ap.add_argument("--method", default="sid-closed", help="a SID method: registered name or path:Class")
    ap.add_argument("--near", type=float, default=0.0, help="after contact, also probe ξ × F (ξ in the ID range)")
    ap.add_argument("--out")
    args = ap.parse_args()
    profile = get_profile(args.profile)
    method = load_method(args.method)
    if not (hasattr(method, "cfg") and hasattr(method, "closed")):
        ap.error(f"--method {args.method}: not a SID method (this probe reads SID's ID head)")
    cfg = method.cfg
    demos = record_demo_set(args.task, method.demos.n, method.demos.placement, 0)
    policy = method.train(demos, args.task, profile)
    observe = make_observer(method.observations)
    info = tasks.get_task(args.task)
    env = gym.make(info.env_id, placement="id")
    rng = np.random.default_rng(7)
    rows = []
    t0 = time.time()
    for ep in range(args.episodes):
        seed = SEED_BASE + ep
        env.reset(seed=seed)
        u = env.unwrapped
        ex = info.make_expert(env, replan=True)
        states, ee, width, holding, grip = [], [], [], [], []
        for _ in range(u.max_steps):  # record the episode's states, then probe them
            states.append(u.get_state_dict())
            # grasp detection reads the last physics step's contacts, which a restored state does not
            # have: record who holds what now, as the episode's own observation would see it
            holding.append(next((k for k in u.object_keys if u.is_grasped(k)), None))
            pro = observe_proprio(env, None)
            ee.append(pro["ee_pose"].astype(np.float64))
            width.append(pro["gripper_width"])
            action = ex.act()
            grip.append(float(np.asarray(action).reshape(-1)[-1]))  # the gripper command
            _, _, _, _, inf = env.step(action)
            if bool(inf["success"][0]) or ex.done:
                break
        seg = detect(np.stack(ee), np.array(width))
        if len(seg.reach) != len(u.stages):
            print(f"episode {ep}: keyframes found {len(seg.reach)} stages, skipped", flush=True)
            continue
        ends = [*seg.stage_bounds, len(ee)]
        policy.reset(EpisodeContext(args.task, "id", "id", ep, seed, env))
        for s, stage in enumerate(u.stages):
            a, r = seg.reach[s]
            closes = close_steps(np.array(grip), a, ends[s] - 1)  # the progress input, as in training
            for t in range(a, ends[s], args.every):
                u.set_state_dict(states[t])
                held = holding[t]
                if held == stage.object_key:
                    continue
                T_tcp = u.tcp_pose()
                for label in ("id", "ood") + (("near",) if args.near > 0 and t > r else ()):
                    if label == "near":
                        offset = _pose(args.near * id_xi(cfg, rng))
                    elif label == "id":
                        offset = _pose(id_xi(cfg, rng) * float(decay(np.array(t), np.array(a), np.array(r), cfg.id_schedule)))
                    else:
                        offset = outer_perturbations(1, cfg.id_max_trans, cfg.id_max_rot, rng, cfg.ood_outer)[0]
                    u.set_state_dict(states[t])
                    if not set_tcp_kinematic(env, T_tcp @ offset, carry=held):
                        continue
                    obs = observe(env, None)
                    obs["wrist_cloud"]["grasped"] = held
                    c = policy.canon(obs, stage.object_key)
                    k = closes[t - a]
                    prog = grasp_odometry(ee[k] if k >= 0 else None, ee[t] @ offset, t - k, cfg.progress_steps)
                    p = policy.ctrl.id_fn(c, float(obs["proprio"]["gripper_width"]), s, prog)  # the policy's p_ID
                    rows.append({"episode": ep, "stage": s, "t": t, "after_contact": t > r, "label": label, "p_id": p})
        print(f"episode {ep}: {len(rows)} probes ({time.time() - t0:.0f}s)", flush=True)
    # latency on one core: a policy query (encoder + flow_steps Euler steps) and a field query
    torch.set_num_threads(1)
    u.set_state_dict(states[0])
    obs = observe(env, None)
    c = policy.canon(obs, u.stages[0].object_key)
    x = np.array(policy.model.meta["X_demo"][0][0])
    lat = {}
    no_close = grasp_odometry(None, np.eye(4))
    # a copy of c each call: the policy reuses one observation's encoder pass, and a query is a new observation
    for name, fn in (("policy_query_ms", lambda: policy.ctrl.policy_fn(copy.copy(c), 0.08, 0, no_close)),
                     ("field_query_ms", lambda: policy.model.field_step(x, 0))):
        fn()
        ts = []
        for _ in range(30):
            t1 = time.perf_counter()
            fn()
            ts.append((time.perf_counter() - t1) * 1000)
        lat[name] = round(float(np.median(ts)), 2)
    env.close()
    pos = np.array([r["p_id"] for r in rows if r["label"] == "id"])
    neg = np.array([r["p_id"] for r in rows if r["label"] == "ood"])
    per_stage = {}
    for s in range(len(u.stages)):
        for part in (False, True):
            sel = [r for r in rows if r["stage"] == s and r["after_contact"] == part]
            per_stage[f"stage{s}_{'after_contact' if part else 'approach'}"] = {
                "auroc": auroc([r["p_id"] for r in sel if r["label"] == "id"], [r["p_id"] for r in sel if r["label"] == "ood"]),
                "n_id": sum(r["label"] == "id" for r in sel), "n_ood": sum(r["label"] == "ood" for r in sel)}
    if args.near > 0:
        for s in range(len(u.stages)):
            near = np.array([r["p_id"] for r in rows if r["stage"] == s and r["label"] == "near"])
            per_stage[f"stage{s}_after_contact"]["near"] = {
                "scale": args.near, "n": int(len(near)), "mean_p_id": float(near.mean()) if len(near) else None,
                "above_eps_id": float((near > cfg.eps_id).mean()) if len(near) else None}
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True).stdout.strip()
    out = {"task": args.task, "profile": profile.name, "checkpoint_demo_set": demos.id, "auroc": auroc(pos, neg),
           "n_id": int(len(pos)), "n_ood": int(len(neg)), "per_stage": per_stage,
           "mean_p_id": {"id": float(pos.mean()) if len(pos) else None, "ood": float(neg.mean()) if len(neg) else None},
           "latency_one_core": lat, "train_s": policy.model.meta["train_s"], "revision": rev,
           "method": args.method, "method_hash": method_hash(method),
           "command": f"python experiments/sid_id_head/sid_id_head.py --task {args.task} --profile {profile.name} "
                      f"--episodes {args.episodes} --every {args.every}"
                      + (f" --method {args.method}" if args.method != "sid-closed" else "")
                      + (f" --near {args.near}" if args.near > 0 else "")}
    path = Path(args.out or HERE / f"id_head_{args.task}_{profile.name}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: out[k] for k in ("task", "auroc", "n_id", "n_ood", "latency_one_core", "train_s")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
