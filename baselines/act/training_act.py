"""ACT's training: the data as the official ``EpisodicDataset`` samples it and the AdamW loop of
``imitate_episodes.py train_bc`` (constant learning rate), resumable through
:class:`baselines.common.checkpoint.TrainSnapshot`. The method and its policy are in
``baselines/act/method_act.py``."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from baselines.act.configuration_act import ACTConfig
from baselines.act.modeling_act import ACTModel, act_loss
from baselines.common.checkpoint import FORMAT, LossCurve, TrainSnapshot, rng_state, save_checkpoint, set_rng_state
from baselines.common.data import flatten_episodes, from_controller, load_demos
from baselines.common.normalization import make_normalizer, mean_std_stats

# demo key → the observation that gives the same image at evaluation (bench.observations)
IMAGE_KEYS = {"global/rgb": "global_rgb", "wrist/image": "wrist_rgb_small"}

SNAPSHOT_EVERY = 500  # steps (≈ 100 s at 0.2 s/step)


def check_cameras(cfg: ACTConfig) -> None:
    unknown = [k for k in cfg.cameras if k not in IMAGE_KEYS]
    if unknown or not cfg.cameras:
        raise ValueError(f"ACT cameras {list(cfg.cameras)}: each must be one of the recorded images {list(IMAGE_KEYS)}")


def image_tensor(images: torch.Tensor, cfg: ACTConfig) -> torch.Tensor:
    """(B, n_cam, H, W, 3) uint8 → (B, n_cam, 3, H, W) float, /255 then ImageNet-normalised (policy.py)."""
    x = images.permute(0, 1, 4, 2, 3).float() / 255.0
    mean = torch.tensor(cfg.image_mean).view(1, 1, 3, 1, 1)
    std = torch.tensor(cfg.image_std).view(1, 1, 3, 1, 1)
    return (x - mean) / std


class ACTData:
    """ACT's training data: flat arrays over every demo step, sampled as the official
    ``EpisodicDataset`` does (an episode, then a uniformly random step of it; the chunk padded past
    the episode's end)."""

    def __init__(self, demos, cfg: ACTConfig):
        check_cameras(cfg)
        ds, arrays = load_demos(demos, [cfg.state_key], list(cfg.cameras))
        self.cfg = cfg
        state, self.starts, self.lengths = flatten_episodes([ep[cfg.state_key] for ep in ds.episodes])
        action, _, _ = flatten_episodes([from_controller(ep["action"]) for ep in ds.episodes])
        self.stats = {"state": mean_std_stats(state, cfg.std_clip), "action": mean_std_stats(action, cfg.std_clip)}
        norm = make_normalizer(self.stats)
        self.state = norm.normalize("state", torch.from_numpy(state.astype(np.float32)))
        self.action = norm.normalize("action", torch.from_numpy(action))
        self.images = torch.from_numpy(np.stack([flatten_episodes(arrays[k])[0] for k in cfg.cameras], axis=1))  # (M, n_cam, H, W, 3) uint8
        self.n_episodes = len(self.lengths)

    def batch(self, episodes: np.ndarray, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        t = (rng.random(len(episodes)) * self.lengths[episodes]).astype(int)
        fut = t[:, None] + np.arange(self.cfg.chunk_size)[None]
        pad = fut >= self.lengths[episodes][:, None]
        idx = self.starts[episodes][:, None] + np.minimum(fut, self.lengths[episodes][:, None] - 1)
        now = torch.from_numpy(self.starts[episodes] + t)
        return (self.state[now], image_tensor(self.images[now], self.cfg), self.action[torch.from_numpy(idx)],
                torch.from_numpy(pad))


def train_act(cfg: ACTConfig, demos, n_steps: int, directory: Path | None = None, progress=None,
              snapshot_every: int = SNAPSHOT_EVERY) -> dict:
    """Train ACT for ``n_steps`` AdamW steps; returns (and saves, given ``directory``) the
    checkpoint. Resumable: see :class:`TrainSnapshot`."""
    t0 = time.time()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    data = ACTData(demos, cfg)
    model = ACTModel(cfg)
    backbone = [p for n, p in model.named_parameters() if n.startswith("backbones.")]
    rest = [p for n, p in model.named_parameters() if not n.startswith("backbones.")]
    opt = torch.optim.AdamW([{"params": rest}, {"params": backbone, "lr": cfg.lr_backbone}], lr=cfg.lr,
                            weight_decay=cfg.weight_decay)
    curve = LossCurve(cfg.log_every)
    order: list[int] = []
    snap = TrainSnapshot(directory, "act", cfg, n_steps, demos, snapshot_every)
    first, spent = 1, 0.0
    if (st := snap.load()) is not None:
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        curve.restore(st["curve"])
        set_rng_state(rng, st["rng"])
        order, first, spent = list(st["order"]), st["step"] + 1, st["train_s"]
    model.train()
    for step in range(first, n_steps + 1):
        while len(order) < cfg.batch_size:  # epochs over the episodes, shuffled (DataLoader(shuffle=True))
            order += rng.permutation(data.n_episodes).tolist()
        eps, order = np.array(order[:cfg.batch_size]), order[cfg.batch_size:]
        state, images, actions, pad = data.batch(eps, rng)
        loss = act_loss(model, state, images, actions, pad, cfg.kl_weight)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        curve.add(step, loss.item(), step == n_steps)
        snap.maybe_save(step, n_steps, lambda order=order: {"model": model.state_dict(), "opt": opt.state_dict(), "curve": curve.state(),
                                                "rng": rng_state(rng), "order": order, "train_s": spent + time.time() - t0})
        if progress:
            progress(step, n_steps, loss.item())
    payload = {"format": FORMAT, "method": "act", "config": cfg.train_dict(), "stats": data.stats,
               "model": model.state_dict(), "steps": n_steps, "demo_set": getattr(demos, "id", None),
               "task": getattr(demos, "task", None), "train_s": round(spent + time.time() - t0, 1)}
    if directory is not None:
        save_checkpoint(Path(directory), payload, curve.points)
        snap.clear()
    payload["curve"] = curve.points
    return payload
