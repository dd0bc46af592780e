"""DP3's training: the windows of ``policy/dp3.py`` / ``common/sampler.py`` and the AdamW loop of
``train.py`` (cosine schedule with warm-up, EMA of the weights), resumable through
:class:`baselines.common.checkpoint.TrainSnapshot`. The method and its policy are in
``baselines/dp3/method_dp3.py``."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from baselines.common.checkpoint import FORMAT, LossCurve, TrainSnapshot, rng_state, save_checkpoint, set_rng_state
from baselines.common.data import ee_state, flatten_episodes, from_controller, load_demos
from baselines.common.normalization import limits_stats, make_normalizer
from baselines.dp3.configuration_dp3 import DP3Config
from baselines.dp3.modeling_dp3 import EMA, DP3Model, fps, make_scheduler

SNAPSHOT_EVERY = 200  # steps (≈ 120 s at 0.6 s/step)


def sample_cloud(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points drawn uniformly (with replacement only when fewer) from a cropped cloud, as the
    demo recorder stores them (``bench.demos.capture_step``); zeros for an empty cloud."""
    points = np.asarray(points, dtype=np.float32)
    if len(points) == 0:
        return np.zeros((n, 3), np.float32)
    return points[rng.choice(len(points), n, replace=len(points) < n)]


class DP3Data:
    """DP3's training windows (``policy/dp3.py``, ``common/sampler.py``): for each current step t ≤
    T − n_action_steps, observations t − n_obs + 1..t and actions t − n_obs + 1..t − n_obs + horizon,
    both clipped to the episode (first / last step repeated)."""

    def __init__(self, demos, cfg: DP3Config):
        ds, arrays = load_demos(demos, ["ee_pose", "gripper_width"], ["global/points"])
        self.cfg = cfg
        state, self.starts, self.lengths = flatten_episodes([ee_state(ep["ee_pose"], ep["gripper_width"]) for ep in ds.episodes])
        action, _, _ = flatten_episodes([from_controller(ep["action"]) for ep in ds.episodes])
        raw, _, _ = flatten_episodes(arrays["global/points"])
        points = fps(torch.from_numpy(raw.astype(np.float32)), cfg.num_points)
        self.stats = {"state": limits_stats(state, cfg.range_eps), "action": limits_stats(action, cfg.range_eps),
                      "points": limits_stats(points.numpy(), cfg.range_eps)}
        norm = make_normalizer(self.stats)
        self.state = norm.normalize("state", torch.from_numpy(state))
        self.action = norm.normalize("action", torch.from_numpy(action))
        self.points = norm.normalize("points", points)
        self.windows = np.array([(e, t) for e, T in enumerate(self.lengths)
                                 for t in range(max(0, T - cfg.n_action_steps) + 1)])

    def batch(self, rows: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        e, t = self.windows[rows, 0], self.windows[rows, 1]
        To, H = self.cfg.n_obs_steps, self.cfg.horizon
        first = t - To + 1
        T = self.lengths[e][:, None]
        obs = self.starts[e][:, None] + np.clip(first[:, None] + np.arange(To)[None], 0, T - 1)
        act = self.starts[e][:, None] + np.clip(first[:, None] + np.arange(H)[None], 0, T - 1)
        obs, act = torch.from_numpy(obs), torch.from_numpy(act)
        return self.points[obs], self.state[obs], self.action[act]


def train_dp3(cfg: DP3Config, demos, n_steps: int, directory: Path | None = None, progress=None,
              snapshot_every: int = SNAPSHOT_EVERY) -> dict:
    """Train DP3 for ``n_steps`` AdamW steps (cosine schedule with warm-up, EMA of the weights);
    returns (and saves, given ``directory``) the checkpoint. Resumable: see :class:`TrainSnapshot`."""
    from diffusers.optimization import get_cosine_schedule_with_warmup

    t0 = time.time()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    data = DP3Data(demos, cfg)
    model = DP3Model(cfg)
    scheduler = make_scheduler(cfg)
    ema = EMA(model, cfg.ema_power, cfg.ema_inv_gamma, cfg.ema_min_value, cfg.ema_max_value, cfg.ema_update_after_step)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=tuple(cfg.betas), eps=cfg.adam_eps, weight_decay=cfg.weight_decay)
    # the official 500 warm-up steps, capped at 10 % of a shorter run (smoke profiles)
    lr_sched = get_cosine_schedule_with_warmup(opt, min(cfg.lr_warmup_steps, n_steps // 10), n_steps)
    curve = LossCurve(cfg.log_every)
    order = np.zeros(0, dtype=int)
    snap = TrainSnapshot(directory, "dp3", cfg, n_steps, demos, snapshot_every)
    first, spent = 1, 0.0
    if (st := snap.load()) is not None:
        model.load_state_dict(st["model"])
        ema.averaged.load_state_dict(st["ema"])
        ema.optimization_step = st["ema_step"]
        opt.load_state_dict(st["opt"])
        lr_sched.load_state_dict(st["lr_sched"])
        curve.restore(st["curve"])
        set_rng_state(rng, st["rng"])
        order, first, spent = np.asarray(st["order"], dtype=int), st["step"] + 1, st["train_s"]
    model.train()
    for step in range(first, n_steps + 1):
        if len(order) < cfg.batch_size:  # epochs over every window, shuffled
            order = np.concatenate([order, rng.permutation(len(data.windows))])
        rows, order = order[:cfg.batch_size], order[cfg.batch_size:]
        points, state, actions = data.batch(rows)
        loss = model.compute_loss(points, state, actions, scheduler)
        opt.zero_grad()
        loss.backward()
        opt.step()
        lr_sched.step()
        ema.step(model)
        curve.add(step, loss.item(), step == n_steps)
        snap.maybe_save(step, n_steps, lambda order=order: {"model": model.state_dict(), "ema": ema.averaged.state_dict(),
                                                "ema_step": ema.optimization_step, "opt": opt.state_dict(),
                                                "lr_sched": lr_sched.state_dict(), "curve": curve.state(),
                                                "rng": rng_state(rng), "order": order, "train_s": spent + time.time() - t0})
        if progress:
            progress(step, n_steps, loss.item())
    payload = {"format": FORMAT, "method": "dp3", "config": cfg.train_dict(), "stats": data.stats,
               "model": model.state_dict(), "ema": ema.averaged.state_dict(), "steps": n_steps,
               "demo_set": getattr(demos, "id", None), "task": getattr(demos, "task", None),
               "train_s": round(spent + time.time() - t0, 1)}
    if directory is not None:
        save_checkpoint(Path(directory), payload, curve.points)
        snap.clear()
    payload["curve"] = curve.points
    return payload
