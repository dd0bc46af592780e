"""DP3 as a benchmark method (docs/design.md §8): ``dp3``, trained on 100 expert demos from the ID
region and evaluated on the ``@id`` streams. Training: ``baselines/dp3/training_dp3.py``;
checkpoints: :mod:`baselines.common.checkpoint`."""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

from baselines.common.checkpoint import load_checkpoint, n_train_steps, progress_printer
from baselines.common.data import ee_state, to_controller
from baselines.common.normalization import make_normalizer
from baselines.dp3.configuration_dp3 import DP3Config
from baselines.dp3.modeling_dp3 import DP3Model, fps, make_scheduler
from baselines.dp3.training_dp3 import sample_cloud, train_dp3
from bench.contract import DemoRequest, EpisodeContext, Method, Profile, checkpoint_dir


class DP3Policy:
    """Executes ``n_action_steps`` actions per DDIM sample (from index n_obs_steps − 1 of the
    predicted window, ``DP3.predict_action``). The policy must see n_obs_steps *consecutive*
    observations before each sample (official ``MultiStepWrapper``), but the evaluator observes
    only when it asks for actions; so the chunk is returned in two parts: the first
    n_action_steps − n_obs_steps + 1 actions at once, then the remaining ones one per call, each call
    recording that step's observation. Episode start: the first observation is repeated."""

    def __init__(self, cfg: DP3Config, model: DP3Model, stats: dict):
        self.cfg, self.model = cfg, model.eval()
        self.norm = make_normalizer(stats)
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
        n = n_train_steps(self.cfg.train_steps, profile)
        ckpt = load_checkpoint(directory, "dp3", self.train_config(), n)
        if ckpt is None:
            ckpt = train_dp3(self.cfg, demos, n, directory, progress_printer(self.name, task))
        return DP3Policy.from_checkpoint(ckpt, self.cfg)
