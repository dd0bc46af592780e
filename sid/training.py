"""Training SID from a demo set: the motion field (per stage, on Ω) and the execution policy with its
ID head (on egocentrically augmented samples). One training serves SID-open and SID-closed.

Seeds: everything derives from ``seed`` (the demo set's seed by default); the OOD start views
that bound Ω come from the env's own OOD placements at seeds 1_000_000 + i, a range no evaluation
stream uses (bench.seeding derives those from (task, setting, stream, i, base seed)).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from bench.dataset import Normalizer
from bench.progress import QuietBar, progress
from sid.configuration_sid import SIDConfig
from sid.data import ACTION_DIM, GRIPPER_DIM, PROGRESS_DIM, TERM_DIM, Augmenter, Frames
from sid.modeling_sid import FieldNet, SIDPolicyNet
from sid.motion_field import field_targets, sample_domain
from tasks.geometry import rot6d, so3_exp, so3_log

OMEGA_SEED_BASE = 1_000_000


@dataclass
class Omega:
    """The bounded pose domain Ω of one field key (camera frame): a position box and a rotation
    range about the object's own axes around a centre rotation."""

    pos_low: np.ndarray
    pos_high: np.ndarray
    R_center: np.ndarray
    rot_low: np.ndarray
    rot_high: np.ndarray
    p_ref: np.ndarray  # the demo states' mean position: the field net's input is (p − p_ref)/(2σ_p)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return sample_domain(n, rng, self.pos_low, self.pos_high, np.eye(3), self.rot_low, self.rot_high,
                             self.R_center, axes_frame="object")

    def to_dict(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Omega:
        return cls(**{k: np.asarray(v, dtype=np.float64) for k, v in d.items()})


def fit_omega(states: np.ndarray, margin_p: float, margin_r: float, p_ref: np.ndarray) -> Omega:
    """The box (with margins) around poses (N, 4, 4): positions per axis, rotations as rotation
    vectors of R_centerᵀ R per object axis, R_center the first state's rotation."""
    Rc = states[0, :3, :3]
    rv = so3_log(np.einsum("ji,njk->nik", Rc, states[:, :3, :3]))
    p = states[:, :3, 3]
    return Omega(p.min(0) - margin_p, p.max(0) + margin_p, Rc, np.maximum(rv.min(0) - margin_r, -np.pi),
                 np.minimum(rv.max(0) + margin_r, np.pi), np.asarray(p_ref, dtype=np.float64))


def near_demo_samples(X_demo: np.ndarray, n: int, sigma_p: float, sigma_r: float, rng: np.random.Generator) -> np.ndarray:
    """Poses near the demo states: a random state moved by N(0, (sσ_p)²) per axis and rotated by
    N(0, (sσ_r)²) about a random axis, s ~ U(0, 1.5). Where v* turns (it shrinks to zero on the
    manifold and its direction changes between nearest states) a uniform draw over Ω is too sparse."""
    X = X_demo[rng.integers(len(X_demo), size=n)].copy()
    s = rng.uniform(0.0, 1.5, size=(n, 1))
    X[:, :3, 3] += rng.normal(size=(n, 3)) * s * sigma_p
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    X[:, :3, :3] = so3_exp(axis * rng.normal(size=(n, 1)) * s * sigma_r) @ X[:, :3, :3]
    return X


def ood_start_views(task: str, keys: list[str], n: int) -> tuple[dict[str, np.ndarray], dict]:
    """T^c_obj of each key at the start look pose of ``n`` OOD placements (Ω must cover them), and
    the wrist camera's model (intrinsics, image size, clipping planes) for frustum culling."""
    import gymnasium as gym

    import tasks
    from tasks.perception import WRIST, intrinsic, object_in_camera

    env = gym.make(tasks.get_task(task).env_id, placement="ood")
    out: dict[str, list] = {k: [] for k in keys}
    try:
        for i in range(n):
            env.reset(seed=OMEGA_SEED_BASE + i)
            for k in keys:
                out[k].append(object_in_camera(env, k))
        cfg = env.unwrapped.scene.sensors[WRIST].config
        cam = {"K": intrinsic(env, WRIST).tolist(), "size": int(cfg.width), "near": float(cfg.near), "far": float(cfg.far)}
    finally:
        env.close()
    return {k: np.stack(v) for k, v in out.items()}, cam


def demo_states(frames: Frames, stage: int) -> np.ndarray:
    """X_demo of one stage: its object's T^c_obj over the approach segments of every demo."""
    k = frames.labels.index(frames.stage_keys[stage])
    out = [frames.obj_in_cam[s.demo][s.start:s.reach_end + 1, k] for s in frames.segments if s.stage == stage]
    return np.concatenate(out)


def field_input(X: np.ndarray, omega: list[Omega], keys: np.ndarray, sigma_p: float) -> tuple[torch.Tensor, torch.Tensor]:
    """((p − p_ref)/(2σ_p), rot6d) of poses X (B, 4, 4) with their field keys: positions in units
    the field varies on (normalising by Ω's 30–70 cm box squeezed the demos into a sliver)."""
    ref = np.stack([omega[k].p_ref for k in keys])
    p = (X[:, :3, 3] - ref) / (2 * sigma_p)
    return torch.as_tensor(p, dtype=torch.float32), torch.as_tensor(rot6d(X[:, :3, :3]), dtype=torch.float32)


def _train_bar(steps: int, what: str, log):
    """The bar of a training (bench.progress: on a terminal, with the loss); none without ``log``."""
    return QuietBar(steps) if log is None else progress(steps, f"[sid] {what}", "step")


def _log_every(steps: int) -> int:
    """Off a terminal, ``log`` gets a loss line every this many steps (a multiple of 50: about 10 lines)."""
    return 50 * max(1, steps // 500)


def train_field(X_demo: list[np.ndarray], omega: list[Omega], symmetries: list[str], cfg: SIDConfig, steps: int,
                rng: np.random.Generator, log=None) -> tuple[FieldNet, list]:
    """Regress f_θ(x, k) on v*(x)/σ at poses drawn uniformly in each key's Ω (§III-B)."""
    n_keys = len(X_demo)
    per = max(1, cfg.field_samples // n_keys)
    scale = np.array([cfg.sigma_p] * 3 + [cfg.sigma_r] * 3)
    Xs, Ys, Ks = [], [], []
    for k in range(n_keys):
        X = omega[k].sample(per - per // 2, rng)  # the paper's uniform draw over Ω ...
        # ... mixed with draws near the demos, and the demo states themselves (where v* = 0)
        X = np.concatenate([X, near_demo_samples(X_demo[k], per // 2, cfg.sigma_p, cfg.sigma_r, rng), X_demo[k]])
        v = field_targets(X, X_demo[k], cfg.sigma_p, cfg.sigma_r, cfg.eta_gain, cfg.eta_max, symmetries[k])
        Xs.append(X)
        Ys.append(v / scale)
        Ks.append(np.full(len(X), k))
    X, Y, K = np.concatenate(Xs), np.concatenate(Ys), np.concatenate(Ks)
    p, r6 = field_input(X, omega, K, cfg.sigma_p)
    Y = torch.as_tensor(Y, dtype=torch.float32)
    K = torch.as_tensor(K)
    seed = int(rng.integers(2**31))
    torch.manual_seed(seed)  # the net's initialisation: seeded, so that trainings are reproducible
    net = FieldNet(n_keys, cfg.field_hidden, cfg.field_layers)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.field_lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(1, steps))
    g = torch.Generator().manual_seed(seed)
    curve = []
    bar, every = _train_bar(steps, "field", log), _log_every(steps)
    for step in range(steps):
        idx = torch.randint(len(Y), (cfg.field_batch,), generator=g)
        loss = (net(p[idx], r6[idx], K[idx]) - Y[idx]).pow(2).sum(1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        bar.update(1)
        if step % 50 == 0 or step == steps - 1:
            curve.append((step, loss.item()))
            bar.set_postfix_str(f"loss {curve[-1][1]:.5f}", refresh=False)
            if log and bar.disable and (step % every == 0 or step == steps - 1):
                log(f"field step {step}/{steps} loss {loss.item():.5f}")
    bar.close()
    return net, curve


PROGRESS_INPUTS = {"none": 0, "grasp_odometry": PROGRESS_DIM}  # SIDConfig.progress_input → input width


def build_policy(n_tasks: int, cfg: SIDConfig) -> SIDPolicyNet:
    if cfg.progress_input not in PROGRESS_INPUTS:
        raise ValueError(f"progress_input {cfg.progress_input!r}: expected one of {sorted(PROGRESS_INPUTS)}")
    return SIDPolicyNet(n_tasks, cfg.horizon, ACTION_DIM, cfg.point_dims, cfg.task_embed, cfg.velocity_hidden,
                        cfg.velocity_layers, PROGRESS_INPUTS[cfg.progress_input])


def action_stats(aug: Augmenter, n: int = 4096) -> dict:
    """Per-dimension mean/std of augmented action chunks (std floored at 0.01: constant dims), and
    their min/max (the sampler's clip range). The gripper command (±1) and the termination target
    ({0, 1}) are mapped to [−1, 1] by fixed stats instead: their data std (a termination is rare)
    would turn a 1 into a ≈ 10σ target."""
    b = aug.id_batch(n)
    a = b["action"][~b["pad"]]
    mean, std = a.mean(0), np.maximum(a.std(0), 0.01)
    mean[GRIPPER_DIM], std[GRIPPER_DIM] = 0.0, 1.0
    mean[TERM_DIM], std[TERM_DIM] = 0.5, 0.5
    lo, hi = a.min(0), a.max(0)
    lo[GRIPPER_DIM], hi[GRIPPER_DIM], lo[TERM_DIM], hi[TERM_DIM] = -1.0, 1.0, 0.0, 1.0
    return {"action": {"mean": mean.tolist(), "std": std.tolist(), "min": lo.tolist(), "max": hi.tolist()}}


def flow_weight(pad: torch.Tensor, term_target: str = "step") -> torch.Tensor:
    """(B, H) padding → (B, H, D) loss weights: every dimension on unpadded steps, and with the
    "step" termination target the termination dimension on all steps (it stays 1 past the end)."""
    w = (~pad).float()[..., None].repeat(1, 1, ACTION_DIM)
    if term_target == "step":
        w[..., TERM_DIM] = 1.0
    return w


def _tensors(batch: dict) -> dict:
    return {k: torch.as_tensor(v) for k, v in batch.items() if k not in ("rows", "T_aug", "T_id")}


def train_policy(aug: Augmenter, n_tasks: int, cfg: SIDConfig, steps: int, seed: int, log=None
                 ) -> tuple[SIDPolicyNet, Normalizer, dict, list]:
    """Flow matching on ID samples + the ID head on ID (label 1) vs OOD (label 0) samples."""
    torch.manual_seed(seed)
    stats = action_stats(aug)
    norm = Normalizer(stats)
    net = build_policy(n_tasks, cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    warm = max(1, steps // 20)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / warm) * 0.5 * (1 + np.cos(np.pi * min(s, steps) / steps)))
    g = torch.Generator().manual_seed(seed)
    bce = torch.nn.BCEWithLogitsLoss()
    curve = []
    t0 = time.time()
    bar, every = _train_bar(steps, "policy", log), _log_every(steps)
    for step in range(steps):
        idb, odb = _tensors(aug.id_batch(cfg.batch)), _tensors(aug.ood_batch(cfg.ood_batch))
        cond = net.condition(idb["points"], idb["mask"], idb["width"], idb["task"], idb["progress"])
        flow = net.flow_loss(cond, norm.normalize("action", idb["action"]), flow_weight(idb["pad"], cfg.term_target), generator=g)
        with torch.no_grad():  # the head sees the encoder's feature through a stop-gradient anyway
            cond_ood = net.condition(odb["points"], odb["mask"], odb["width"], odb["task"], odb["progress"])
            cond_id = cond if "id_points" not in idb else net.condition(  # SIDConfig.id_floor
                idb["id_points"], idb["id_mask"], idb["width"], idb["task"], idb["id_progress"])
        logits = torch.cat([net.id_logit(cond_id), net.id_logit(cond_ood)])
        labels = torch.cat([torch.ones(len(cond)), torch.zeros(len(cond_ood))])
        head = bce(logits, labels)
        loss = flow + head
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        bar.update(1)
        if step % 50 == 0 or step == steps - 1:
            acc = float(((logits > 0).float() == labels).float().mean())
            curve.append((step, flow.item(), head.item(), acc))
            bar.set_postfix_str(f"flow {curve[-1][1]:.4f} id {curve[-1][2]:.4f} acc {acc:.3f}", refresh=False)
            if log and bar.disable and (step % every == 0 or step == steps - 1):
                log(f"policy step {step}/{steps} flow {float(flow):.4f} id {float(head):.4f} acc {acc:.3f} "
                    f"({time.time() - t0:.0f}s)")
    bar.close()
    return net, norm, stats, curve
