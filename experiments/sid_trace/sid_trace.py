"""Trace one SID episode step by step: what the controller decided and where the robot was.

    .venv/bin/python experiments/sid_trace/sid_trace.py --task pnp_box --setting ood --index 0 [--seed 0]
                                          [--method sid-closed] [--stream workspace] [--profile paper]
                                          [--corruption-probe N] [--episode-seed S]

Runs episode ``index`` of (task, setting, stream — default the method's first —, base seed) exactly as ``bench run``
does (same episode seed, same checkpoint: it must exist or it is trained first) and prints one line
whenever the controller's (stage, mode) changes or the policy is queried: the step, the stage and
mode, p_ID, the env's stage flags, the TCP position, the joint positions of the scene's articulated
objects, the executed part of the chunk's termination and gripper dimensions, and the ground-truth
distance (σ units) from the stage target's object-in-camera pose to its nearest demo approach state:
how far from the demos the policy was asked to act. Ends with the controller's stats (routes, field
calls, handovers). At each grasp (the step its object first counts as grasped) a ``contact`` line
gives, one step before, the object's origin in the TCP frame minus the demos' at their own contact
(mm) and the turn between them (a rotation vector in the TCP frame, degrees); before it, each query
line gives the same against the demos' contact ("pre-grasp"), and once held, the in-hand pose against
the demos' settled one. ``--episode-seed S`` resets to seed S instead (a demo's own scene: the seeds
are in its trajectory.json). With ``--corruption-probe N`` each p_ID line also gives the median p_ID of the
same observation under each part of the segmentation-corruption model alone (clean, erosion,
fragment, stray, all), N draws each from the probe's own generators: which part the ID head rejects
(e.g. the stray points in pnp_box ``dynamic``, experiments/stray_fix/). A debugging tool: it reads privileged state
for the printout only; nothing it prints reaches the method, and the probe draws leave the
episode's own random stream untouched.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    from bench.contract import EpisodeContext, get_profile
    from bench.demos import demo_set_id
    from bench.episode import make_env
    from bench.evaluator import DEMO_SEED, Job, streams_for, trained_policy
    from bench.observations import make_observer
    from bench.registry import load_method
    from bench.seeding import episode_seed
    from sid.data import GRIPPER_DIM, TERM_DIM
    from sid.se3 import nearest
    from tasks.geometry import inv

    ap = argparse.ArgumentParser()
    ap.add_argument("--task", required=True)
    ap.add_argument("--setting", default="ood")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="base seed")
    ap.add_argument("--method", default="sid-closed")
    ap.add_argument("--stream", default=None, help="episode stream (dynamic/clutter: id or workspace); "
                                                   "default the method's first")
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--episode-seed", type=int, default=None,
                    help="reset to this episode seed instead of the evaluator's (e.g. a demo's, from its trajectory.json)")
    ap.add_argument("--corruption-probe", type=int, metavar="N", default=0,
                    help="at each p_ID query also print p_ID under each corruption part alone (N draws each)")
    ap.add_argument("--in-hand-spread", type=int, metavar="N", default=0,
                    help="instead of a trace: how far each grasped object's in-hand pose in the N-demo set lies "
                         "from demo 0's (the expert's own grasp variation), then exit")
    args = ap.parse_args()
    if args.in_hand_spread:
        return in_hand_spread(args.task, args.in_hand_spread)

    method = load_method(args.method)
    if not hasattr(method, "closed"):
        print(f"error: {args.method!r} is not a SID method", file=sys.stderr)
        return 2
    streams = streams_for(method, args.setting)
    stream = args.stream or streams[0]
    if stream not in streams:
        print(f"error: {args.method} is evaluated on {', '.join(streams)} in {args.setting}, not {stream!r}", file=sys.stderr)
        return 2
    seed = args.episode_seed if args.episode_seed is not None else episode_seed(args.task, args.setting, stream, args.index, args.seed)
    job = Job(method.spec, args.task, args.setting, stream, args.index, seed, get_profile(args.profile),
              demo_set_id(args.task, method.demos.placement, method.demos.n, DEMO_SEED))
    _, policy, _ = trained_policy(job)
    env = make_env(job.task, job.setting, job.stream)  # as the evaluator makes an episode's env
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

    probe = CorruptionProbe(policy, args.corruption_probe) if args.corruption_probe else None

    def traced_id(c, width, stage, progress):
        last["p_id"] = id_fn(c, width, stage, progress)
        if probe is not None:
            last["probe"] = probe(last["obs"], meta["stage_keys"][stage], width, stage, progress)
        return last["p_id"]

    ctrl.policy_fn, ctrl.id_fn = traced_chunk, traced_id
    demo_hold, demo_contact, X_stage = demo_reference_poses(job.demo_set, args.task, list(u.object_keys), list(meta["stage_keys"]))
    print(f"{args.method} {args.task} {args.setting}@{stream} index {args.index} seed {seed} (base {args.seed})")
    arts = {k: a for k, a in u.scene.articulations.items() if a is not u.agent.robot}
    prev, before_contact = None, {}
    for t in range(u.max_steps):
        for key in demo_contact:  # each grasp at its contact: the fingers' pose against the demos'
            T = inv(u.tcp_pose()) @ u.object_pose(key)
            if not u.is_grasped(key):
                before_contact[key] = T
            elif key in before_contact:
                B = before_contact.pop(key)
                print(f"{t:4d} contact {key}: one step before, {key}'s origin in the TCP frame minus the demos' (mm) "
                      + offsets(B, demo_contact[key]), flush=True)
        obs = observe(env, raw)
        last["obs"] = obs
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
            if "probe" in last:
                line += " (" + " ".join(f"{k} {v:.2f}" for k, v in last.pop("probe").items()) + ")"
            if state != prev and ctrl.mode != "done":  # can the stage's target be seen from here?
                line += " target " + target_view(obs, meta["stage_keys"][ctrl.stage])
            if "chunk" in last:
                a = last.pop("chunk")[: cfg.n_exec]
                line += f" term {np.round(a[:, TERM_DIM], 2).tolist()} grip {np.round(a[:, GRIPPER_DIM], 1).tolist()}"
                s = min(ctrl.stage, len(meta["stage_keys"]) - 1)
                x = np.asarray(obs["object_poses"]["objects"][meta["stage_keys"][s]])
                j, d = nearest(x, np.asarray(meta["X_demo"][s]), cfg.sigma_p, cfg.sigma_r, meta["symmetries"][s])
                line += f" GT d(x, X_demo) {d:.2f}σ (state {j})"
                j, d = nearest(x, X_stage[s], cfg.sigma_p, cfg.sigma_r, meta["symmetries"][s])
                line += f" d(x, stage) {d:.2f}σ ({X_stage[s + len(X_stage) // 2][j]} to its end)"
                held = [k for k in u.object_keys if u.is_grasped(k)]
                key = meta["stage_keys"][s]
                if not held and key in demo_contact:  # before the grasp: the fingers against the demos' at contact
                    T = inv(u.tcp_pose()) @ u.object_pose(key)
                    line += f" pre-grasp {key}'s origin in the TCP frame minus the demos' at contact (mm) " + offsets(T, demo_contact[key])
                if held and held[0] in demo_hold:  # the grasp against the demos' (what the policy saw in hand)
                    T = inv(u.tcp_pose()) @ u.object_pose(held[0])
                    line += f" in-hand {held[0]} vs demos " + " ".join(
                        "{:.0f}mm/{:.0f}° (TCP-frame axis·angle {})".format(*pose_gap(D, T), turn_in_tcp(D, T)) for D in demo_hold[held[0]])
            print(line, flush=True)
        prev = state
        if out["terminate"] or bool(info["success"][0]):
            break
    print(f"end at step {t}: success {bool(info['success'][0])}")
    print(ctrl.stats.to_dict())
    return 0


class CorruptionProbe:
    """p_ID of one observation under each part of the corruption model alone: the median of n draws,
    each from a canonicaliser and a point sampler of the probe's own (seeded) generators."""

    def __init__(self, policy, n: int):
        from dataclasses import replace

        from sid.perception import CorruptionModel

        m = CorruptionModel()
        none = {"erosion_px": (0, 0), "p_fragment": 0.0, "stray_frac": (0.0, 0.0), "p_confuse": 0.0}
        part = {"erosion": {"erosion_px": m.erosion_px}, "fragment": {"p_fragment": 1.0},
                "stray": {"stray_frac": m.stray_frac}}
        self.variants = {"clean": None, **{k: replace(m, **{**none, **v}) for k, v in part.items()}, "all": m}
        self.policy, self.n = policy, n
        self.rng = np.random.default_rng(0)

    def __call__(self, obs: dict, key: str, width: float, stage: int, progress: np.ndarray) -> dict[str, float]:
        from sid.perception import Canonicaliser

        pol, out = self.policy, {}
        for name, model in self.variants.items():
            vals = []
            for _ in range(self.n):
                canon = Canonicaliser(pol.refs, model is not None, np.random.default_rng(self.rng.integers(2**31)),
                                      "noisy-oracle", corruption=model, lookalike_of=pol.canon.lookalike_of)  # p_ID reads the segments
                vals.append(pol.p_id(pol.encode(canon(obs, key), width, stage, progress, self.rng)))
            out[name] = float(np.median(vals))
        return out


def target_view(obs: dict, key: str) -> str:
    """The wrist camera's view of ``key`` (ground truth): its segment's point count and whether its
    origin projects inside the image, in front of the camera."""
    wc, poses = obs["wrist_cloud"], obs["object_poses"]
    n = int((wc["label"] == list(wc["labels"]).index(key)).sum())
    p = np.asarray(poses["objects"][key])[:3, 3]
    K = np.asarray(poses["K"])
    u, v = (K @ p)[:2] / max(p[2], 1e-9)
    inside = p[2] > 0 and 0 <= u < 2 * K[0, 2] and 0 <= v < 2 * K[1, 2]
    return f"{n} pts, origin {'in' if inside else 'out of'} view at z {p[2]:.2f} m"


def pose_gap(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """Position (mm) and rotation (degrees) between two poses."""
    from tasks.geometry import rotation_angle

    return 1000 * float(np.linalg.norm(B[:3, 3] - A[:3, 3])), float(np.degrees(rotation_angle(A[:3, :3].T @ B[:3, :3])))


def turn_in_tcp(A: np.ndarray, B: np.ndarray) -> list[float]:
    """The rotation from in-hand pose A to in-hand pose B (both T^tcp_obj) as a rotation vector in the
    TCP frame, degrees: which way the held object sits turned in the fingers."""
    from tasks.geometry import so3_log

    return np.round(np.degrees(so3_log(B[:3, :3] @ A[:3, :3].T)), 1).tolist()


def offsets(T: np.ndarray, refs: list[np.ndarray]) -> str:
    """An in-hand pose T (T^tcp_obj) against each reference: position difference (mm) and turn."""
    return " ".join(f"{np.round(1000 * (T[:3, 3] - D[:3, 3]), 1).tolist()} turn {turn_in_tcp(D, T)}°" for D in refs)


def demo_reference_poses(demo_set: str, task: str, keys: list[str], stage_keys: list[str]) -> tuple[dict, dict, dict]:
    """From the demos the method trained on: per grasped key, each demo's in-hand pose T^ee_obj (T^ee_c ·
    T^c_obj) 10 steps into its held frames (settled, before any release) and one step before its first
    held frame (contact); per stage s, T^c_obj of its
    target over the whole stage (approach and execution: the policy's segment), all demos stacked, and
    under key s + n_stages each pose's step counted from its stage's last step."""
    import h5py

    from bench.dataset import trajectory_names
    from bench.demos import demo_root

    hold: dict[str, list[np.ndarray]] = {}
    contact: dict[str, list[np.ndarray]] = {}
    stage: dict[int, list] = {}
    n = len(stage_keys)
    with h5py.File(demo_root() / task / demo_set / "trajectory.h5", "r") as f:
        for name in trajectory_names(f):
            g = f[name]["sid_bench"]
            labels = json.loads(g["wrist"].attrs["labels"])
            held, T_ee_c, oic = g["wrist/grasped"][:], g["T_ee_c"][:].astype(np.float64), g["obj_in_cam"][:].astype(np.float64)
            for h in sorted(set(held.tolist()) - {-1}):
                key = labels[h]
                t = np.flatnonzero(held == h)
                contact.setdefault(key, []).append(T_ee_c @ oic[max(t[0] - 1, 0), keys.index(key)])  # one step before
                t = t[min(10, len(t) // 4)]  # settled in the fingers, before any release
                hold.setdefault(key, []).append(T_ee_c @ oic[t, keys.index(key)])  # T_ee_c: one per demo
            ends = np.flatnonzero(g["terminate"][:])
            for s, key in enumerate(stage_keys):
                a = 0 if s == 0 else int(ends[s - 1]) + 1
                stage.setdefault(s, []).append(oic[a : ends[s] + 1, keys.index(key)])
                stage.setdefault(s + n, []).append(np.arange(a, ends[s] + 1) - ends[s])
    return hold, contact, {k: np.concatenate(v) for k, v in stage.items()}


def in_hand_spread(task: str, n: int) -> int:
    import gymnasium as gym

    import tasks
    from bench.contract import DemoRequest
    from bench.demos import find_demo_set

    demos = find_demo_set(task, DemoRequest(n=n))
    if demos is None:
        print(f"error: no {n}-demo set of {task} in the cache (bench demos --task {task} --n {n})", file=sys.stderr)
        return 2
    env = gym.make(tasks.get_task(task).env_id)
    keys = list(env.unwrapped.object_keys)
    env.close()
    hold, _, _ = demo_reference_poses(demos.id, task, keys, [])
    for key, Ts in hold.items():
        dp, dr = np.array([pose_gap(Ts[0], T) for T in Ts]).T
        print(f"{task} {key}: {len(Ts)} demos, in-hand pose vs demo 0: position median {np.median(dp):.1f} / "
              f"p90 {np.percentile(dp, 90):.1f} / max {max(dp):.1f} mm, rotation median {np.median(dr):.1f} / "
              f"p90 {np.percentile(dr, 90):.1f} / max {max(dr):.1f}°")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
