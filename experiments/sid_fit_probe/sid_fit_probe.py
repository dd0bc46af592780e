"""How well SID's trained policy fits its own training frames: is its aim biased?

    .venv/bin/python experiments/sid_fit_probe/sid_fit_probe.py --task hang_cup [--stage 0] [--profile paper]

Loads the cached checkpoint of ``--method`` (default ``sid-closed``) for the task's 2-demo set (``bench train --method
sid-closed --task T`` first), draws training batches from the same :class:`sid.data.Augmenter` the
training used — the demos' own frames (no camera perturbation) and augmented ones — keeps the frames
of ``--stage`` with no object in the hand and before the stage's grasp (``--held``: those with an
object in the hand instead), samples the
policy's chunk for each and prints the mean and spread of (sampled − target) translation summed over
the executed steps (``n_exec``), per axis of the EE frame, in mm. A bias here would be the fit's;
none here and a bias in rollouts (experiments/sid_trace/sid_trace.py's contact lines) points at the rollout.
On the augmented frames also the *correction gain*, per phase (steps before the stage's reach end)
and EE axis: the augmented target minus the demo's own chunk at that frame is the correction the
label asks for, the sampled chunk minus the demo's what the policy commands; the gain is the
least-squares slope of the second on the first (1: the policy asks for the whole correction, 0: it
replays the demo's motion whatever the offset).
Also the same with the hand points laid out as the live ``sid.data.policy_input`` does (2·n_hand
drawn from gripper ∪ held object in proportion to their pixel counts) instead of the training layout
(n_hand of each). Reads no evaluation seed; all draws from ``--seed``.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def chunk_error(model, cfg, b: dict, sel: np.ndarray, g: torch.Generator, pts=None, mask=None) -> np.ndarray:
    """(n, 3) sampled − target translation over the executed steps (first order: summed), mm."""
    pts = b["points"][sel] if pts is None else pts
    mask = b["mask"][sel] if mask is None else mask
    with torch.no_grad():
        cond = model.policy.condition(torch.from_numpy(pts).float(), torch.from_numpy(mask),
                                      torch.from_numpy(b["width"][sel]).float(), torch.from_numpy(b["task"][sel]),
                                      torch.from_numpy(b["progress"][sel]).float())
        a = model.policy.sample(cond, cfg.flow_steps, generator=g, clip=model.clip)
    a = model.norm.unnormalize("action", a).numpy()
    k = cfg.n_exec
    return 1000 * (a[:, :k, :3].sum(1) - b["action"][sel][:, :k, :3].sum(1))


def demo_motion(frames, aug, rows: np.ndarray, k: int) -> np.ndarray:
    """(n, 3) the demo's own chunk translation at frames ``rows`` (no perturbation), summed over k steps, mm."""
    out = np.zeros((len(rows), 3))
    for i, r in enumerate(rows):
        d = frames.segments[frames.seg[r]].demo
        out[i] = frames.actions[d][aug.chunk_t[r, :k]][:, :3, 3].sum(0)
    return 1000 * out


PHASE_BINS = ((-1000, -24), (-24, -16), (-16, -8), (-8, 1), (1, 1000))  # steps relative to the reach end


def print_gains(corr: np.ndarray, err: np.ndarray, phase: np.ndarray) -> None:
    """The correction gain (module docstring) per phase bin: slope of commanded on asked correction."""
    pred = corr + err
    for lo, hi in PHASE_BINS:
        m = (phase >= lo) & (phase < hi)
        if m.sum() < 10:
            continue
        c, p = corr[m].astype(np.float64), pred[m].astype(np.float64)
        gain = (p * c).sum(0) / np.maximum((c * c).sum(0), 1e-9)
        where = f"[{lo}, {hi})" if lo > -1000 and hi < 1000 else (f"< {hi}" if lo == -1000 else f">= {lo}")
        print(f"  gain, steps to reach end {where:10s} n {int(m.sum()):4d}  asked |c| {np.round(np.abs(c).mean(0), 1).tolist()} mm"
              f"  gain {np.round(gain, 2).tolist()}")


def live_hand_layout(frames, rows: np.ndarray, pts: np.ndarray, mask: np.ndarray, counts: list, grasped: list,
                     grip_label: int, nt: int, nh: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The batch's points with the hand part redrawn as ``sid.data.policy_input`` draws it live."""
    pts, mask = pts.copy(), mask.copy()
    P = frames.hand.shape[2]
    for i, r in enumerate(rows):
        d, t = frames.segments[frames.seg[r]].demo, frames.t[r]
        c, h = counts[d][t], grasped[d][t]
        n_obj = c[h] if frames.hand_ok[r, 1] and h >= 0 else 0
        p_obj = n_obj / max(1, n_obj + c[grip_label])
        take_obj = rng.random(2 * nh) < p_obj
        obj = frames.hand[r, 1][rng.integers(P, size=2 * nh)]
        grip = frames.hand[r, 0][rng.integers(P, size=2 * nh)]
        pts[i, nt:, :3] = np.where(take_obj[:, None], obj, grip)
        mask[i, nt:] = True
    return pts, mask


def main() -> int:
    from bench.log import quiet_maniskill

    quiet_maniskill()
    import h5py

    from bench.contract import get_profile
    from bench.dataset import trajectory_names
    from bench.demos import demo_root, demo_set_id
    from bench.evaluator import DEMO_SEED, Job, trained_policy
    from bench.registry import load_method
    from sid.data import Augmenter, load_frames

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--method", default="sid-closed", help="a SID method (registered name or module:Class)")
    ap.add_argument("--stage", type=int, default=0)
    ap.add_argument("--held", action="store_true", help="the stage's frames with an object in the hand")
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--batches", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    method = load_method(args.method)
    demo_set = demo_set_id(args.task, method.demos.placement, method.demos.n, DEMO_SEED)
    job = Job(method.spec, args.task, "id", "id", 0, 0, get_profile(args.profile), demo_set)
    _, policy, _ = trained_policy(job)
    model, cfg, meta = policy.model, policy.cfg, policy.model.meta
    h5_path = demo_root() / args.task / demo_set / "trajectory.h5"
    frames = load_frames(h5_path, meta["stage_keys"])
    cam = meta["camera"]
    rng = np.random.default_rng(args.seed)
    g = torch.Generator().manual_seed(args.seed)
    torch.set_num_threads(1)
    with h5py.File(h5_path, "r") as f:
        wrist = [f[n]["sid_bench/wrist"] for n in trajectory_names(f)]
        counts, grasped = [w["count"][:] for w in wrist], [w["grasped"][:] for w in wrist]
    labels = frames.labels
    nt, nh = cfg.n_target_points, cfg.n_hand_points
    print(f"{args.task} stage {args.stage} ({'held' if args.held else 'before the grasp'}), checkpoint on {demo_set}, "
          f"{args.batches} batches of {cfg.batch}; mm over the {cfg.n_exec} executed steps, EE frame x / y / z")
    for kind in ("demo frames", "augmented"):
        aug = Augmenter(frames, cfg, np.asarray(cam["K"]), cam["size"], cam["near"], cam["far"], rng)
        if kind == "demo frames":
            aug.xi[:] = 0  # every trajectory is the demo itself
        errs, live, motion, corr, phase = [], [], [], [], []
        for _ in range(args.batches):
            b = aug.id_batch(cfg.batch)
            rows = b["rows"]
            in_hand = frames.hand_ok[rows, 1]
            sel = (frames.task[rows] == args.stage) & (in_hand if args.held else (~in_hand & (frames.close[rows] < 0)))
            if not sel.any():
                continue
            errs.append(chunk_error(model, cfg, b, sel, g))
            pts, mask = live_hand_layout(frames, rows[sel], b["points"][sel], b["mask"][sel], counts, grasped,
                                         labels.index("gripper"), nt, nh, rng)
            live.append(chunk_error(model, cfg, b, sel, g, pts, mask))
            motion.append(1000 * b["action"][sel][:, : cfg.n_exec, :3].sum(1))
            corr.append(1000 * b["action"][sel][:, : cfg.n_exec, :3].sum(1) - demo_motion(frames, aug, rows[sel], cfg.n_exec))
            phase.append([frames.t[r] - frames.segments[frames.seg[r]].reach_end for r in rows[sel]])
        if not errs:
            print(f"{kind}: no frames of that kind")
            continue
        for name, e in (("training hand layout", errs), ("live hand layout", live)):
            e = np.concatenate(e).astype(np.float64)
            print(f"{kind:12s} {name:21s} n {len(e):4d}  mean {np.round(e.mean(0), 2).tolist()}  sd {np.round(e.std(0), 2).tolist()}"
                  f"  sem {np.round(e.std(0) / np.sqrt(len(e)), 2).tolist()}")
        m = np.concatenate(motion).astype(np.float64)
        print(f"{kind:12s} target motion            mean {np.round(m.mean(0), 1).tolist()}  sd {np.round(m.std(0), 1).tolist()}")
        if kind == "augmented":
            print_gains(np.concatenate(corr), np.concatenate(errs), np.concatenate(phase))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
