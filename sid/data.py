"""SID's training data from a demo set: per-stage segments found by the keyframe heuristic, and
batches of egocentrically augmented samples drawn on the fly (paper §III-C, Appendix B).

A *frame* is one demo step inside a stage's policy segment [reach start, the stage's termination
step] (the return to the look pose after it is the pipeline's, not the policy's). Its observation
is the stage target's segment and the hand's (gripper, and a grasped object) in the camera frame,
and the gripper width; its action chunk is the next H relative EE motions (xyz + rot6d), gripper
commands and termination targets within the segment, padded past its end. The termination
target of chunk step i is 1 from the stage's termination step on (a step function, supervised on
padded steps too): with a one-step spike (1 only at the end step) the flag was one positive in a
stage's ~100 frames and the sampler overshot it (pnp_box, base seed 0: termination values of 10–65
and a 40 cm jump at the end of open_box, the stage never ended); the step also makes "this stage is
done" the answer at every state past its end, which is where an overshooting rollout lands.

Augmented trajectories: ``n_aug`` per (demo, stage), each one ID perturbation ξ drawn once and
decayed over the stage's approach segment (identity from its end on), so a frame t of trajectory j
gets T_aug(t) = pert(s(t)·ξ_j) and its chunk a_aug = T_aug(t+i)⁻¹ a_{t+i} T_aug(t+i+1). OOD
negatives for the ID head: an independent outer-range perturbation per frame, anywhere along the
segments (approach and after contact alike), whenever the target is not held. The head's positives
are these same samples, unless ``SIDConfig.id_floor`` > 0: then they are drawn again with the
trajectory's ξ scaled by max(s(t), id_floor) where the target is not held (``id_points`` …).

The progress input (``SIDConfig.progress_input``, our addition to the paper's o_t = (P_t, g_t)):
the EE motion since the gripper last closed in the current stage, T_close⁻¹·T_now, and the time
since then; zero (with a zero flag) before any close. While the hand pulls a handle or lifts a
grasped object the segmented view of target ∪ hand does not change, so how far that motion has
gone is not in o_t; this odometry is, and it is the same for every placement (a motion in the
hand's own frame). The time
matters where the hand waits: the expert holds still while its fingers close on a handle
(open_drawer) and then pulls; with the motion alone those frames all read "no motion yet", and the
policy held the handle until the timeout (base seed 0, id 3/10 for sid-open).
Augmented frames use the perturbed poses at both ends: T_close·T_aug(close) and T_now·T_aug(t).

In-hand augmentation (``SIDConfig.in_hand_max_trans`` / ``in_hand_max_rot``, ours; off by default):
in a stage that starts with an object in the hand, augmented trajectory j also gets a constant
in-hand offset Δ_j (drawn once per trajectory and stage, not decayed): the held object keeps the
demo's world path and the EE is at T_ee·Δ_j, i.e. the object sits Δ_j⁻¹ away in the hand. Every
frame of the stage is then seen from the EE perturbed by Δ_j·T_aug(t), so the target reprojects by
Δ_j·T_aug(t), the held object's points by Δ_j alone (it moves with the hand under T_aug), and the
chunk follows the demo's EE path offset by Δ_j, which carries the held object along the demo's path.

Tracking gain (``SIDConfig.tracking_gain`` κ, ours; 1 = off, the paper's relabelling): the demos'
action is measured pose → commanded target, and each step's target is relative to the pose measured
then, so of a one-step change of the target the arm realises only κ before the next target replaces
it (the rest is never made up). The paper's a_aug = T_aug(t)⁻¹ a_t T_aug(t+1) moves the target by the
decay's change s(t+1) − s(t), of which a rollout then realises κ: it contracts onto the demo κ times
as fast as the labels say and is still off at the reach end, where no label corrects it. With κ < 1
the target carries s_cmd = s(t) + (s(t+1) − s(t))/κ instead, so that the arm, realising κ of the
change, is at s(t+1)·ξ at the next step (exact for translations along a path of constant orientation
under a first-order tracker; tests/test_sid_method.py).

Only the target's points move (reprojection, frustum-culled); the hand's stay (but for the in-hand
offset above). Culled points are masked out, and the encoder max-pools over valid points only, which equals resampling the
survivors to a fixed count (a max over a set ignores duplicates).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import h5py
import numpy as np

from bench.dataset import trajectory_names
from bench.keyframes import detect
from sid.reproject import camera_transform_for_ee_perturbation, ee_perturbation, frustum_mask, sample_perturbations
from tasks.geometry import inv, rot6d, transform_points

ACTION_DIM = 11  # xyz (3) + rot6d (6) + gripper command + termination
GRIPPER_DIM, TERM_DIM = 9, 10
PROGRESS_DIM = 11  # closed-in-this-stage flag, translation / 10 cm, rot6d − rot6d(I), time
_ROT6D_I = rot6d(np.eye(3))


def grasp_odometry(T_close: np.ndarray | None, T_now: np.ndarray, steps: int = 0, max_steps: int = 40) -> np.ndarray:
    """The progress input of one state (module docstring): T_close⁻¹·T_now as (flag, xyz / 0.1 m,
    rot6d − rot6d(I)) and ``steps`` control steps since the close, min(steps, max_steps) / 20 (see
    ``SIDConfig.progress_steps``); zeros when the gripper has not closed in this stage (``T_close`` None)."""
    out = np.zeros(PROGRESS_DIM, np.float32)
    if T_close is not None:
        d = inv(T_close) @ T_now
        out[0] = 1.0
        out[1:4] = d[:3, 3] / 0.1
        out[4:10] = rot6d(d[:3, :3]) - _ROT6D_I
        out[10] = min(steps, max_steps) / 20.0
    return out


def close_steps(grip_cmd: np.ndarray, start: int, end: int) -> np.ndarray:
    """For each step t of [start, end]: the last step c ∈ (start, t) whose gripper command closed
    (open > 0 at c − 1, closed ≤ 0 at c), or −1. Strictly before t: the observation at step c is
    taken before its close command runs (as the controller sees it). A grasp held from an earlier
    stage is no close, nor are fingers closed from the stage's first command on."""
    out = np.full(end - start + 1, -1, np.int64)
    last = -1
    for t in range(start, end + 1):
        out[t - start] = last
        if t > start and grip_cmd[t - 1] > 0 >= grip_cmd[t]:
            last = t
    return out


def gripper_levels(h5_path) -> tuple[float, ...]:
    """The distinct gripper commands of a demo set (sorted, rounded to 1e-3), with open +1 and closed
    −1 always among them: what a sampled gripper value snaps to (sid/pipeline.py: gripper_command)."""
    levels = {-1.0, 1.0}
    with h5py.File(h5_path, "r") as f:
        for name in trajectory_names(f):
            levels |= {round(float(v), 3) for v in np.unique(f[name]["sid_bench/gripper_cmd"][:])}
    return tuple(sorted(levels))


class SIDDataError(Exception):
    pass


@dataclass
class StageSegment:
    demo: int
    stage: int
    start: int  # first step of the stage's reaching
    reach_end: int  # last step of the reaching (approach) segment
    end: int  # the stage's termination step


@dataclass
class Frames:
    """All demo frames of all policy segments, flattened; arrays indexed by frame."""

    target: np.ndarray  # (F, P, 3) float32, target segment (P resampled points), zeros where absent
    target_ok: np.ndarray  # (F,) bool: the target is visible and not held
    hand: np.ndarray  # (F, 2, P, 3): gripper points, grasped object's points
    hand_ok: np.ndarray  # (F, 2) bool
    width: np.ndarray  # (F,)
    task: np.ndarray  # (F,) stage index (= task key index)
    t: np.ndarray  # (F,) step within its demo
    close: np.ndarray  # (F,) the step the gripper last closed in the frame's stage (close_steps), or −1
    seg: np.ndarray  # (F,) index into segments
    segments: list[StageSegment]
    actions: list[np.ndarray]  # per demo (T, 4, 4) float64 relative EE actions
    ee: list[np.ndarray]  # per demo (T, 4, 4) float64 EE poses
    grip_cmd: list[np.ndarray]  # per demo (T,)
    T_ee_c: list[np.ndarray]  # per demo (4, 4)
    obj_in_cam: list[np.ndarray]  # per demo (T, K, 4, 4)
    first_counts: list[np.ndarray]  # per demo (S,) pixel counts of each segment at the first frame
    labels: list[str]
    stage_keys: list[str]  # object key per stage


def load_frames(h5_path, stage_keys: list[str]) -> Frames:
    """Read a demo set's trajectories and cut them into stage segments with the keyframe heuristic."""
    target, target_ok, hand, hand_ok, width, task, tt, segi, close = [], [], [], [], [], [], [], [], []
    segments, actions, ees, grip_cmd, T_ee_c, obj_in_cam, first_counts = [], [], [], [], [], [], []
    labels: list[str] = []
    with h5py.File(h5_path, "r") as f:
        names = trajectory_names(f)
        if not names:
            raise SIDDataError(f"{h5_path}: no trajectories")
        for d, name in enumerate(names):
            g = f[name]["sid_bench"]
            labels = json.loads(g["wrist"].attrs["labels"])
            pts = g["wrist/points"][:].astype(np.float32)
            count = g["wrist/count"][:]
            grasped = g["wrist/grasped"][:]
            ee = g["ee_pose"][:].astype(np.float64)
            w = g["gripper_width"][:].astype(np.float64)
            term = np.flatnonzero(g["terminate"][:])
            seg = detect(ee, w)
            n_st = len(stage_keys)
            if len(seg.reach) != n_st or len(term) != n_st:
                raise SIDDataError(f"{name}: the keyframe heuristic found {len(seg.reach)} stages and the demo has "
                                   f"{len(term)} termination flags; the task has {n_st}")
            actions.append(g["rel_action"][:].astype(np.float64))
            ees.append(ee)
            grip_cmd.append(g["gripper_cmd"][:].astype(np.float64))
            T_ee_c.append(g["T_ee_c"][:].astype(np.float64))
            obj_in_cam.append(g["obj_in_cam"][:].astype(np.float64))
            first_counts.append(count[0].copy())
            g_idx = labels.index("gripper")
            for s, key in enumerate(stage_keys):
                a, r = seg.reach[s]
                e = int(term[s])
                if not a <= r <= e:
                    raise SIDDataError(f"{name} stage {s}: reach [{a}, {r}] does not end before termination at {e}")
                segments.append(StageSegment(d, s, int(a), int(r), e))
                k = labels.index(key)
                close.extend(close_steps(grip_cmd[-1], a, e))
                for t in range(a, e + 1):
                    held = int(grasped[t])
                    target.append(pts[t, k])
                    target_ok.append(count[t, k] > 0 and held != k)
                    other = pts[t, held] if held >= 0 else np.zeros_like(pts[t, g_idx])
                    hand.append(np.stack([pts[t, g_idx], other]))
                    hand_ok.append([count[t, g_idx] > 0, held >= 0])
                    width.append(w[t])
                    task.append(s)
                    tt.append(t)
                    segi.append(len(segments) - 1)
    return Frames(np.stack(target), np.array(target_ok), np.stack(hand), np.array(hand_ok, bool),
                  np.array(width, np.float32), np.array(task, np.int64), np.array(tt), np.array(close, np.int64),
                  np.array(segi), segments, actions, ees, grip_cmd, T_ee_c, obj_in_cam, first_counts, labels, list(stage_keys))


def held_at_start(frames: Frames) -> np.ndarray:
    """(n_segments,) bool: the segment's first frame has an object in the hand."""
    _, first = np.unique(frames.seg, return_index=True)  # every segment has frames, in order
    return frames.hand_ok[first, 1].astype(bool)


def encode_actions(rel: np.ndarray, grip: np.ndarray, term: np.ndarray) -> np.ndarray:
    """(…, 4, 4) relative motions + gripper + termination → (…, 11)."""
    return np.concatenate([rel[..., :3, 3], rot6d(rel[..., :3, :3]), grip[..., None], term[..., None]], axis=-1)


def decay(t: np.ndarray, start: np.ndarray, reach_end: np.ndarray, schedule: str = "cosine") -> np.ndarray:
    """Perturbation scale s(t): 1 at the segment's first frame, 0 at its reach end and after."""
    n = np.maximum(reach_end - start, 1)
    u = np.clip((t - start) / n, 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * u)) if schedule == "cosine" else 1.0 - u


class Augmenter:
    """Draws training batches (see the module docstring); all randomness from ``rng``."""

    def __init__(self, frames: Frames, cfg, K: np.ndarray, image_size: int, near: float, far: float,
                 rng: np.random.Generator):
        self.f, self.cfg, self.K, self.size, self.near, self.far, self.rng = frames, cfg, K, image_size, near, far, rng
        n_seg = len(frames.segments)
        # one ID perturbation per augmented trajectory and stage segment; trajectory 0 is the demo itself
        per_demo = cfg.n_aug_trajectories // max(1, len({s.demo for s in frames.segments}))  # 0: no augmentation
        self.xi = sample_perturbations(n_seg * per_demo, cfg.id_max_trans, cfg.id_max_rot, 0.0, 1.0, rng).reshape(n_seg, per_demo, 6)
        self.xi = np.concatenate([np.zeros((n_seg, 1, 6)), self.xi], axis=1)
        # the in-hand offset Δ of each (segment, trajectory): zero for the demo itself and for segments
        # that start without a held object; drawn only when enabled (the draws above stay as they were)
        self.delta = np.zeros_like(self.xi)
        if cfg.in_hand_max_trans > 0 or cfg.in_hand_max_rot > 0:
            held = held_at_start(frames)
            d = sample_perturbations(n_seg * per_demo, cfg.in_hand_max_trans, cfg.in_hand_max_rot, 0.0, 1.0, rng)
            self.delta[:, 1:] = d.reshape(n_seg, per_demo, 6) * held[:, None, None]
        # action chunks of every frame, unperturbed, with their padding mask (past the segment's end)
        H = cfg.horizon
        self.chunk_t = np.zeros((len(frames.t), H + 1), np.int64)
        self.pad = np.zeros((len(frames.t), H), bool)
        for i, (t, s) in enumerate(zip(frames.t, frames.seg, strict=True)):
            e = frames.segments[s].end
            idx = t + np.arange(H + 1)
            self.pad[i] = idx[:H] > e
            self.chunk_t[i] = np.minimum(idx, e)

    def id_batch(self, B: int) -> dict:
        f, cfg, rng = self.f, self.cfg, self.rng
        rows = rng.integers(len(f.t), size=B)
        traj = rng.integers(self.xi.shape[1], size=B)
        segs = [f.segments[s] for s in f.seg[rows]]
        start = np.array([s.start for s in segs])
        rend = np.array([s.reach_end for s in segs])
        xi = self.xi[f.seg[rows], traj]
        steps = self.chunk_t[rows]  # (B, H+1) demo steps of the chunk (clamped at the segment end)
        t0 = f.t[rows]
        # (B, H+1, 4, 4): the trajectory's ξ scaled by the decay at each chunk step, after its in-hand offset Δ
        D = ee_perturbation(self.delta[f.seg[rows], traj])
        s = decay(steps, start[:, None], rend[:, None], cfg.id_schedule)
        T_aug = D[:, None] @ ee_perturbation(s[..., None] * xi[:, None, :])
        # the commanded target of chunk step i carries the perturbation the arm must reach at i+1; with
        # a tracking gain κ < 1 it leads by the change the arm would otherwise miss (module docstring)
        s_cmd = s[:, :-1] + (s[:, 1:] - s[:, :-1]) / cfg.tracking_gain
        T_cmd = T_aug[:, 1:] if cfg.tracking_gain == 1.0 else D[:, None] @ ee_perturbation(s_cmd[..., None] * xi[:, None, :])
        acts = np.zeros((B, cfg.horizon, ACTION_DIM), np.float32)
        for b in range(B):
            d = segs[b].demo
            st = steps[b, :cfg.horizon]
            a = inv(T_aug[b, :-1]) @ f.actions[d][st] @ T_cmd[b]
            k = t0[b] + np.arange(cfg.horizon)
            term = ((k >= segs[b].end) if cfg.term_target == "step" else (k == segs[b].end)).astype(np.float64)
            acts[b] = encode_actions(a, f.grip_cmd[d][st], term)
        # without in-hand offsets (the default) the held points stay as they are: no per-sample loop
        demos, D_held = [g.demo for g in segs], (D if self.delta.any() else None)
        pts, mask = self._observation(rows, T_aug[:, 0], demos, D_held)
        c = f.close[rows]
        s_close = decay(c, start, rend, cfg.id_schedule)
        T_aug_close = D @ ee_perturbation(s_close[:, None] * xi)
        out = {"points": pts, "mask": mask, "width": f.width[rows], "task": f.task[rows], "action": acts,
               "pad": self.pad[rows], "progress": self._progress(rows, T_aug_close, T_aug[:, 0]), "rows": rows,
               "T_aug": T_aug, "T_in_hand": D}
        if cfg.id_floor > 0:  # the ID head's own positives (SIDConfig.id_floor); no draws while off
            ok = f.target_ok[rows]
            s_id, s_id_close = (np.where(ok, np.maximum(v, cfg.id_floor), v) for v in (s[:, 0], s_close))
            T_id = D @ ee_perturbation(s_id[:, None] * xi)
            out["id_points"], out["id_mask"] = self._observation(rows, T_id, demos, D_held)
            out["id_progress"] = self._progress(rows, D @ ee_perturbation(s_id_close[:, None] * xi), T_id)
            out["T_id"] = T_id
        return out

    def ood_batch(self, B: int) -> dict:
        f, cfg, rng = self.f, self.cfg, self.rng
        ok = np.flatnonzero(f.target_ok)
        rows = ok[rng.integers(len(ok), size=B)]
        xi = sample_perturbations(B, cfg.id_max_trans, cfg.id_max_rot, cfg.ood_outer[0], cfg.ood_outer[1], rng)
        T_aug = ee_perturbation(xi)
        pts, mask = self._observation(rows, T_aug, [f.segments[s].demo for s in f.seg[rows]])
        T_close = np.broadcast_to(np.eye(4), T_aug.shape)  # a disturbance moves the hand now, not at the grasp
        return {"points": pts, "mask": mask, "width": f.width[rows], "task": f.task[rows],
                "progress": self._progress(rows, T_close, T_aug), "rows": rows, "T_aug": T_aug}

    def _progress(self, rows: np.ndarray, T_aug_close: np.ndarray, T_aug_now: np.ndarray) -> np.ndarray:
        """(B, PROGRESS_DIM) grasp odometry of frames ``rows`` seen from the perturbed EE poses."""
        f = self.f
        out = np.zeros((len(rows), PROGRESS_DIM), np.float32)
        for b, r in enumerate(rows):
            c = f.close[r]
            if c >= 0:
                ee = f.ee[f.segments[f.seg[r]].demo]
                out[b] = grasp_odometry(ee[c] @ T_aug_close[b], ee[f.t[r]] @ T_aug_now[b], int(f.t[r] - c),
                                        self.cfg.progress_steps)
        return out

    def _observation(self, rows: np.ndarray, T_aug: np.ndarray, demos: list[int],
                     D: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Policy input (B, N, 4) = [xyz, is_target] and validity mask (B, N) for frames ``rows``
        seen from the EE perturbed by T_aug (B, 4, 4); a held object's points move by the in-hand
        offsets D (B, 4, 4) (module docstring), the gripper's stay."""
        f, cfg, rng = self.f, self.cfg, self.rng
        B, P = len(rows), f.target.shape[1]
        nt, nh = cfg.n_target_points, cfg.n_hand_points
        ti = rng.integers(P, size=(B, nt))
        hi = rng.integers(P, size=(B, 2, nh))
        tgt = np.take_along_axis(f.target[rows], ti[..., None], axis=1).astype(np.float64)
        for b in range(B):
            tgt[b] = transform_points(camera_transform_for_ee_perturbation(f.T_ee_c[demos[b]], T_aug[b]), tgt[b])
        t_mask = frustum_mask(tgt.reshape(-1, 3), self.K, self.size, self.size, self.near, self.far).reshape(B, nt)
        t_mask &= f.target_ok[rows][:, None]
        hand = np.take_along_axis(f.hand[rows], hi[..., None], axis=2).astype(np.float64)  # (B, 2, nh, 3)
        if D is not None:
            for b in range(B):
                hand[b, 1] = transform_points(camera_transform_for_ee_perturbation(f.T_ee_c[demos[b]], D[b]), hand[b, 1])
        hand = hand.reshape(B, 2 * nh, 3)
        h_mask = np.repeat(f.hand_ok[rows], nh, axis=1)
        pts = np.concatenate([np.concatenate([tgt, np.ones((B, nt, 1))], -1),
                              np.concatenate([hand, np.zeros((B, 2 * nh, 1))], -1)], axis=1).astype(np.float32)
        return pts, np.concatenate([t_mask, h_mask], axis=1)


def policy_input(target: np.ndarray, hand: np.ndarray, cfg, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One live observation → (1, N, 4) points and (1, N) mask, in the training layout (target
    resampled to n_target_points, hand to 2·n_hand_points)."""
    nt, nh = cfg.n_target_points, cfg.n_hand_points
    out = np.zeros((1, nt + 2 * nh, 4), np.float32)
    mask = np.zeros((1, nt + 2 * nh), bool)
    if len(target):
        out[0, :nt, :3] = target[rng.integers(len(target), size=nt)]
        out[0, :nt, 3] = 1.0
        mask[0, :nt] = True
    if len(hand):
        out[0, nt:, :3] = hand[rng.integers(len(hand), size=2 * nh)]
        mask[0, nt:] = True
    return out, mask
