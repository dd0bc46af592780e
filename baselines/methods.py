"""The imitation baselines of the paper's tables as methods (docs/design.md §8): ACT (``act``) and DP3
(``dp3``), trained on 100 expert demos from the ID region and evaluated on the ``@id`` streams.

Both keep normalisation apart from the network: statistics are computed from the demos at training
time, applied here through :class:`bench.dataset.Normalizer` and stored in the checkpoint with the
weights. ``train`` trains for ``config.train_steps × profile.train_scale`` steps, saves
``model.pt`` and the loss curve ``loss_curve.json`` (``[[step, mean loss over the last log_every
steps], ...]``) under :func:`bench.contract.checkpoint_dir`, and reloads that checkpoint when it
exists and was trained with the same configuration (a mismatched one is refused with
:class:`CheckpointMismatch`).

Actions: both networks predict the recorded controller action (absolute ``pd_ee_pose`` EE target
and gripper command) with its rotation as a 6-D rotation (10-d); :func:`to_controller` maps the
output back to the controller's 7-d xyz + Euler XYZ + gripper (see the configuration modules).
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import torch
from mani_skill.utils.geometry.rotation_conversions import euler_angles_to_matrix, matrix_to_euler_angles

from baselines.act.configuration_act import ACTConfig
from baselines.act.modeling_act import ACTModel, TemporalEnsembler, act_loss
from baselines.dp3.configuration_dp3 import DP3Config
from baselines.dp3.modeling_dp3 import EMA, DP3Model, fps, make_scheduler
from bench.atomic import atomic_path, write_json_atomic
from bench.contract import DemoRequest, EpisodeContext, Method, Profile, checkpoint_dir
from bench.dataset import DemoWindows, Normalizer, trajectory_names
from tasks.geometry import rot6d, rot6d_to_matrix

CHECKPOINT = "model.pt"
LOSS_CURVE = "loss_curve.json"
RESUME = "resume.pt"  # the training state of an unfinished run (see TrainSnapshot)
FORMAT = 1


class CheckpointMismatch(ValueError):
    """A checkpoint on disk was trained with another configuration than the one asked for."""


# ---------------------------------------------------------------------------------------------- actions and state
def from_controller(actions: np.ndarray) -> np.ndarray:
    """(..., 7) controller actions (xyz, Euler XYZ, gripper) → (..., 10) xyz, rot6d, gripper."""
    a = np.asarray(actions, dtype=np.float64)
    R = euler_angles_to_matrix(torch.as_tensor(a[..., 3:6]), "XYZ").numpy()
    return np.concatenate([a[..., :3], rot6d(R), a[..., 6:7]], axis=-1).astype(np.float32)


def to_controller(actions: np.ndarray) -> np.ndarray:
    """(..., 10) xyz, rot6d, gripper → (..., 7) controller actions (the rotation re-orthonormalised)."""
    a = np.asarray(actions, dtype=np.float64)
    euler = matrix_to_euler_angles(torch.as_tensor(rot6d_to_matrix(a[..., 3:9])), "XYZ").numpy()
    return np.concatenate([a[..., :3], euler, a[..., 9:10]], axis=-1).astype(np.float32)


def ee_state(ee_pose: np.ndarray, gripper_width: np.ndarray) -> np.ndarray:
    """(..., 10) DP3's state: TCP xyz and rot6d in the robot base, gripper width."""
    T = np.asarray(ee_pose, dtype=np.float64)
    g = np.asarray(gripper_width, dtype=np.float64)[..., None]
    return np.concatenate([T[..., :3, 3], rot6d(T[..., :3, :3]), g], axis=-1).astype(np.float32)


# ---------------------------------------------------------------------------------------------- statistics
def mean_std_stats(x: np.ndarray, std_clip: float = 0.0) -> dict:
    """Per-dimension mean/std (std clipped from below, as ACT's ``get_norm_stats``), min, max."""
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    return {"mean": x.mean(0).tolist(), "std": np.maximum(x.std(0), std_clip).tolist(), "min": x.min(0).tolist(),
            "max": x.max(0).tolist()}


def limits_stats(x: np.ndarray, range_eps: float = 1e-4) -> dict:
    """Stats that make :class:`Normalizer` map [min, max] to [-1, 1] per dimension (diffusion
    policy's ``LinearNormalizer`` in mode ``limits``; a dimension whose range is below
    ``range_eps`` is only shifted, its minimum to 0)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, np.asarray(x).shape[-1])
    lo, hi = x.min(0), x.max(0)
    flat = hi - lo < range_eps
    center = np.where(flat, lo, (hi + lo) / 2)
    half = np.where(flat, 1.0, (hi - lo) / 2)
    return {"mean": center.tolist(), "std": half.tolist(), "min": lo.tolist(), "max": hi.tolist()}


def _normalizer(stats: dict) -> Normalizer:
    return Normalizer(stats, eps=0.0)


# ---------------------------------------------------------------------------------------------- demos
def load_demos(demos, obs_keys: list[str], array_keys: list[str] = ()) -> tuple[DemoWindows, dict[str, np.ndarray]]:
    """The demo set through :class:`DemoWindows` (low-dimensional ``obs_keys`` and the controller
    actions) plus the large per-step arrays ``array_keys`` (images, clouds) read straight from the
    files in the same episode order (DemoWindows' statistics would flatten them into float64)."""
    ds = DemoWindows(demos, obs_keys=obs_keys, action_form="controller", n_obs=1, horizon=1)
    arrays: dict[str, list[np.ndarray]] = {k: [] for k in array_keys}
    for s in ds.sets:
        with h5py.File(s.h5, "r") as f:
            for name in trajectory_names(f):
                for k in array_keys:
                    arrays[k].append(f[name]["sid_bench"][k][:])
    return ds, {k: v for k, v in arrays.items()}


def _flat(episodes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenated per-step arrays, each episode's start offset and length."""
    lengths = np.array([len(e) for e in episodes])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return np.concatenate(episodes), starts, lengths


# ---------------------------------------------------------------------------------------------- checkpoints
def save_checkpoint(directory: Path, payload: dict, curve: list) -> Path:
    """Write ``model.pt`` and ``loss_curve.json`` atomically (temp file, then rename)."""
    path = directory / CHECKPOINT
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    write_json_atomic(directory / LOSS_CURVE, {"method": payload["method"], "task": payload.get("task"),
                                              "demo_set": payload.get("demo_set"), "steps": payload["steps"],
                                              "train_s": payload.get("train_s"), "config": payload["config"],
                                              "curve": curve}, indent=None)
    return path


class TrainSnapshot:
    """Resumable training. Every ``every`` steps the whole training state (weights, optimiser,
    schedule, EMA, both RNGs, the epoch order, the loss curve) goes atomically to
    ``<directory>/resume.pt`` with the run's identity (method, train config, step budget, demo set);
    a run of the same identity resumes from it and reaches the same weights as one never stopped,
    and the final checkpoint removes it. A snapshot of another identity is ignored (overwritten)."""

    def __init__(self, directory: Path | None, method: str, cfg, n_steps: int, demos, every: int, log=print):
        self.path = Path(directory) / RESUME if directory is not None else None
        key = {"method": method, "config": cfg.train_dict(), "steps": n_steps, "demo_set": getattr(demos, "id", None)}
        self.key, self.every, self.log = json.loads(json.dumps(key)), max(1, every), log

    def load(self) -> dict | None:
        if self.path is None or not self.path.exists():
            return None
        state = torch.load(self.path, map_location="cpu", weights_only=False)  # our own file: numpy RNG state
        if state.get("key") != self.key:
            if self.log:
                self.log(f"{self.path}: a snapshot of another run; starting over")
            return None
        if self.log:
            self.log(f"resuming from {self.path} at step {state['step']}")
        return state

    def maybe_save(self, step: int, n_steps: int, state: Callable[[], dict]) -> None:
        """``state`` builds the training state; called only on a snapshot step (not every step)."""
        if self.path is None or step % self.every or step == n_steps:
            return
        with atomic_path(self.path) as tmp:
            torch.save({"key": self.key, "step": step, **state()}, tmp)

    def clear(self) -> None:
        if self.path is not None:
            self.path.unlink(missing_ok=True)


def _rng_state(rng: np.random.Generator) -> dict:
    return {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}


def _set_rng_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])


def load_checkpoint(directory: Path, method: str, train_config: dict, steps: int | None = None) -> dict | None:
    """The checkpoint in ``directory`` if there is one; raises :class:`CheckpointMismatch` when it
    belongs to another method, configuration or step budget."""
    path = Path(directory) / CHECKPOINT
    if not path.exists():
        return None
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") != FORMAT or ckpt.get("method") != method:
        raise CheckpointMismatch(f"{path}: not a {method} checkpoint of format {FORMAT} "
                                 f"(found {ckpt.get('method')!r}, format {ckpt.get('format')!r}); delete it to retrain")
    stored = json.loads(json.dumps(ckpt["config"]))
    wanted = json.loads(json.dumps(train_config))
    if stored != wanted:
        diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
        raise CheckpointMismatch(f"{path}: trained with another {method} config (differs in {', '.join(diff)}); "
                                 "delete it to retrain or use the config it was trained with")
    if steps is not None and ckpt["steps"] != steps:
        raise CheckpointMismatch(f"{path}: trained for {ckpt['steps']} steps, this run asks for {steps}; delete it to retrain")
    return ckpt


def _n_steps(train_steps: int, profile: Profile) -> int:
    return max(1, int(round(train_steps * profile.train_scale)))


def _printer(name: str, task: str):
    """Progress of a long training on stderr, about every 10 % of the steps."""
    import sys

    t0 = time.time()

    def progress(step: int, total: int, loss: float) -> None:
        if step == total or step % max(1, total // 10) == 0:
            print(f"[{name}] {task}: step {step}/{total} loss {loss:.4f} ({time.time() - t0:.0f}s)", file=sys.stderr, flush=True)

    return progress


class _Curve:
    """Mean loss over each ``every`` steps → [(step, loss)]."""

    def __init__(self, every: int):
        self.every, self.points, self.acc = max(1, every), [], []

    def state(self) -> dict:
        return {"points": self.points, "acc": self.acc}

    def restore(self, state: dict) -> None:
        self.points, self.acc = [list(p) for p in state["points"]], list(state["acc"])

    def add(self, step: int, loss: float, last: bool) -> None:
        self.acc.append(loss)
        if len(self.acc) >= self.every or (last and self.acc):
            self.points.append([step, float(np.mean(self.acc))])
            self.acc = []


# ---------------------------------------------------------------------------------------------- ACT
# demo key → the observation that gives the same image at evaluation (bench.observations)
IMAGE_KEYS = {"global/rgb": "global_rgb", "wrist/image": "wrist_rgb_small"}


def _check_cameras(cfg: ACTConfig) -> None:
    unknown = [k for k in cfg.cameras if k not in IMAGE_KEYS]
    if unknown or not cfg.cameras:
        raise ValueError(f"ACT cameras {list(cfg.cameras)}: each must be one of the recorded images {list(IMAGE_KEYS)}")


class ACTData:
    """ACT's training data: flat arrays over every demo step, sampled as the official
    ``EpisodicDataset`` does (an episode, then a uniformly random step of it; the chunk padded past
    the episode's end)."""

    def __init__(self, demos, cfg: ACTConfig):
        _check_cameras(cfg)
        ds, arrays = load_demos(demos, [cfg.state_key], list(cfg.cameras))
        self.cfg = cfg
        state, self.starts, self.lengths = _flat([ep[cfg.state_key] for ep in ds.episodes])
        action, _, _ = _flat([from_controller(ep["action"]) for ep in ds.episodes])
        self.stats = {"state": mean_std_stats(state, cfg.std_clip), "action": mean_std_stats(action, cfg.std_clip)}
        norm = _normalizer(self.stats)
        self.state = norm.normalize("state", torch.from_numpy(state.astype(np.float32)))
        self.action = norm.normalize("action", torch.from_numpy(action))
        self.images = torch.from_numpy(np.stack([_flat(arrays[k])[0] for k in cfg.cameras], axis=1))  # (M, n_cam, H, W, 3) uint8
        self.n_episodes = len(self.lengths)

    def batch(self, episodes: np.ndarray, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        t = (rng.random(len(episodes)) * self.lengths[episodes]).astype(int)
        fut = t[:, None] + np.arange(self.cfg.chunk_size)[None]
        pad = fut >= self.lengths[episodes][:, None]
        idx = self.starts[episodes][:, None] + np.minimum(fut, self.lengths[episodes][:, None] - 1)
        now = torch.from_numpy(self.starts[episodes] + t)
        return (self.state[now], image_tensor(self.images[now], self.cfg), self.action[torch.from_numpy(idx)],
                torch.from_numpy(pad))


def image_tensor(images: torch.Tensor, cfg: ACTConfig) -> torch.Tensor:
    """(B, n_cam, H, W, 3) uint8 → (B, n_cam, 3, H, W) float, /255 then ImageNet-normalised (policy.py)."""
    x = images.permute(0, 1, 4, 2, 3).float() / 255.0
    mean = torch.tensor(cfg.image_mean).view(1, 1, 3, 1, 1)
    std = torch.tensor(cfg.image_std).view(1, 1, 3, 1, 1)
    return (x - mean) / std


ACT_SNAPSHOT_EVERY = 500  # steps (≈ 100 s at 0.2 s/step)
DP3_SNAPSHOT_EVERY = 200  # steps (≈ 120 s at 0.6 s/step)


def train_act(cfg: ACTConfig, demos, n_steps: int, directory: Path | None = None, progress=None,
              snapshot_every: int = ACT_SNAPSHOT_EVERY) -> dict:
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
    curve = _Curve(cfg.log_every)
    order: list[int] = []
    snap = TrainSnapshot(directory, "act", cfg, n_steps, demos, snapshot_every)
    first, spent = 1, 0.0
    if (st := snap.load()) is not None:
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        curve.restore(st["curve"])
        _set_rng_state(rng, st["rng"])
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
                                                "rng": _rng_state(rng), "order": order, "train_s": spent + time.time() - t0})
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


class ACTPolicy:
    """Chunked execution: each query returns the whole (chunk_size, 7) chunk, executed in order
    (official ``query_frequency = num_queries``); with temporal ensembling the policy is queried
    every step and returns one ensembled action."""

    def __init__(self, cfg: ACTConfig, model: ACTModel, stats: dict):
        self.cfg, self.model = cfg, model.eval()
        self.norm = _normalizer(stats)
        self.ensembler = TemporalEnsembler(cfg.ensemble_m) if cfg.temporal_ensemble else None
        self.t = 0
        self.queries = 0

    @classmethod
    def from_checkpoint(cls, ckpt: dict, cfg: ACTConfig) -> ACTPolicy:
        model = ACTModel(cfg)
        model.load_state_dict(ckpt["model"])
        return cls(cfg, model, ckpt["stats"])

    def reset(self, episode: EpisodeContext) -> None:
        self.t, self.queries = 0, 0
        if self.ensembler:
            self.ensembler.reset()

    def predict(self, obs: dict) -> np.ndarray:
        """(chunk_size, 10) unnormalised xyz + rot6d + gripper for one observation."""
        state = torch.as_tensor(np.asarray(obs["proprio"][self.cfg.state_key], dtype=np.float32))[None]
        imgs = [np.asarray(obs[IMAGE_KEYS[k]]) for k in self.cfg.cameras]
        imgs = [np.clip(i * 255.0, 0, 255).astype(np.uint8) if i.dtype != np.uint8 else i for i in imgs]
        images = image_tensor(torch.from_numpy(np.stack(imgs))[None], self.cfg)
        with torch.no_grad():
            a_hat, _, _ = self.model(self.norm.normalize("state", state), images)
        self.queries += 1
        return self.norm.unnormalize("action", a_hat[0]).numpy()

    def act(self, obs: dict) -> dict:
        chunk = self.predict(obs)
        if self.ensembler is None:
            self.t += len(chunk)
            return {"action": to_controller(chunk)}
        self.ensembler.add(self.t, chunk)
        a = self.ensembler.action(self.t)
        self.t += 1
        return {"action": to_controller(a)}

    def episode_stats(self) -> dict:
        return {"queries": self.queries}


class ACT(Method):
    name = "act"
    description = "ACT (Zhao et al. 2023): CVAE transformer over the global and wrist RGB images and joint positions, action chunks"
    observations = ("proprio", "global_rgb", "wrist_rgb_small")  # those of the default cameras; see __init__
    demos = DemoRequest(100, "id")
    eval_streams = ("id",)
    perception = "rgb"
    train_group = "act"

    def __init__(self, config: ACTConfig | None = None):
        self.cfg = config or ACTConfig()
        _check_cameras(self.cfg)
        self.observations = ("proprio", *(IMAGE_KEYS[k] for k in self.cfg.cameras))

    def config(self) -> dict:
        return self.cfg.to_dict()

    def train_config(self) -> dict:
        return self.cfg.train_dict()

    def train(self, demos, task: str, profile: Profile) -> ACTPolicy:
        if demos is None:
            raise ValueError("ACT trains on demos; got none")
        directory = checkpoint_dir(self, task, demos.id, profile)
        n = _n_steps(self.cfg.train_steps, profile)
        ckpt = load_checkpoint(directory, "act", self.train_config(), n)
        if ckpt is None:
            ckpt = train_act(self.cfg, demos, n, directory, _printer(self.name, task))
        return ACTPolicy.from_checkpoint(ckpt, self.cfg)


class ACTTemporalEnsemble(ACT):
    """ACT's variant with temporal ensembling (``imitate_episodes.py --temporal_agg``): queried every
    step, the overlapping chunks' actions averaged with weights exp(−m·i). Inference only, so it
    shares ACT's checkpoint (the same train group and training config)."""

    name = "act-te"
    description = "ACT with temporal ensembling (queried every step, exp(-m*i) weights); ACT's checkpoint"

    def __init__(self, config: ACTConfig | None = None):
        super().__init__(replace(config or ACTConfig(), temporal_ensemble=True))


# ---------------------------------------------------------------------------------------------- DP3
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
        state, self.starts, self.lengths = _flat([ee_state(ep["ee_pose"], ep["gripper_width"]) for ep in ds.episodes])
        action, _, _ = _flat([from_controller(ep["action"]) for ep in ds.episodes])
        raw, _, _ = _flat(arrays["global/points"])
        points = fps(torch.from_numpy(raw.astype(np.float32)), cfg.num_points)
        self.stats = {"state": limits_stats(state, cfg.range_eps), "action": limits_stats(action, cfg.range_eps),
                      "points": limits_stats(points.numpy(), cfg.range_eps)}
        norm = _normalizer(self.stats)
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
              snapshot_every: int = DP3_SNAPSHOT_EVERY) -> dict:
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
    curve = _Curve(cfg.log_every)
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
        _set_rng_state(rng, st["rng"])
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
                                                "rng": _rng_state(rng), "order": order, "train_s": spent + time.time() - t0})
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


class DP3Policy:
    """Executes ``n_action_steps`` actions per DDIM sample (from index n_obs_steps − 1 of the
    predicted window, ``DP3.predict_action``). The policy must see n_obs_steps *consecutive*
    observations before each sample (official ``MultiStepWrapper``), but the evaluator observes
    only when it asks for actions; so the chunk is returned in two parts: the first
    n_action_steps − n_obs_steps + 1 actions at once, then the remaining ones one per call, each call
    recording that step's observation. Episode start: the first observation is repeated."""

    def __init__(self, cfg: DP3Config, model: DP3Model, stats: dict):
        self.cfg, self.model = cfg, model.eval()
        self.norm = _normalizer(stats)
        self.scheduler = make_scheduler(cfg)
        self.rng = np.random.default_rng(0)
        self.generator = torch.Generator().manual_seed(0)
        self.history: deque = deque(maxlen=cfg.n_obs_steps)
        self.pending: list[np.ndarray] = []
        self.t = 0
        self.queries = 0

    @classmethod
    def from_checkpoint(cls, ckpt: dict, cfg: DP3Config) -> DP3Policy:
        model = DP3Model(cfg)
        model.load_state_dict(ckpt["ema"] if cfg.use_ema else ckpt["model"])
        return cls(cfg, model, ckpt["stats"])

    def reset(self, episode: EpisodeContext) -> None:
        self.rng = episode.rng
        self.generator = torch.Generator().manual_seed(int(episode.rng.integers(2**63 - 1)))
        self.history.clear()
        self.pending, self.t, self.queries = [], 0, 0

    def frame(self, obs: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised (num_points, 3) FPS cloud and (state_dim,) state of one observation."""
        raw = sample_cloud(obs["global_cloud"]["points"], 1024, self.rng)  # as the demos store it (bench.demos.GLOBAL_POINTS)
        pts = fps(torch.from_numpy(raw)[None], self.cfg.num_points)[0]
        p = obs["proprio"]
        state = torch.from_numpy(ee_state(p["ee_pose"], np.float32(p["gripper_width"])))
        return self.norm.normalize("points", pts), self.norm.normalize("state", state)

    def predict(self) -> np.ndarray:
        """(horizon, 10) unnormalised actions from the observation history."""
        To = self.cfg.n_obs_steps
        frames = [self.history[0]] * (To - len(self.history)) + list(self.history)
        pts = torch.stack([f[1][0] for f in frames])[None]
        state = torch.stack([f[1][1] for f in frames])[None]
        a = self.model.sample(pts, state, self.scheduler, self.cfg.num_inference_steps, self.generator)
        self.queries += 1
        return self.norm.unnormalize("action", a[0]).numpy()

    def act(self, obs: dict) -> dict:
        if self.history and self.history[-1][0] != self.t - 1:
            self.history.clear()  # only consecutive steps form a history
        self.history.append((self.t, self.frame(obs)))
        if self.pending:
            self.t += 1
            return {"action": self.pending.pop(0)}
        To, Ta = self.cfg.n_obs_steps, self.cfg.n_action_steps
        actions = to_controller(self.predict()[To - 1:To - 1 + Ta])
        n_now = max(1, len(actions) - (To - 1))
        self.pending = list(actions[n_now:])
        self.t += n_now
        return {"action": actions[:n_now]}

    def episode_stats(self) -> dict:
        return {"queries": self.queries}


class DP3(Method):
    name = "dp3"
    description = "DP3 (Ze et al. 2024): point-cloud encoder + Conv1D-UNet diffusion over the cropped global-camera cloud and EE state"
    observations = ("proprio", "global_cloud")
    demos = DemoRequest(100, "id")
    eval_streams = ("id",)
    perception = "global-cloud"
    train_group = "dp3"

    def __init__(self, config: DP3Config | None = None):
        self.cfg = config or DP3Config()

    def config(self) -> dict:
        return self.cfg.to_dict()

    def train_config(self) -> dict:
        return self.cfg.train_dict()

    def train(self, demos, task: str, profile: Profile) -> DP3Policy:
        if demos is None:
            raise ValueError("DP3 trains on demos; got none")
        directory = checkpoint_dir(self, task, demos.id, profile)
        n = _n_steps(self.cfg.train_steps, profile)
        ckpt = load_checkpoint(directory, "dp3", self.train_config(), n)
        if ckpt is None:
            ckpt = train_dp3(self.cfg, demos, n, directory, _printer(self.name, task))
        return DP3Policy.from_checkpoint(ckpt, self.cfg)
