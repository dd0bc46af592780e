"""ACT as benchmark methods (docs/design.md §8): ``act`` (chunked execution) and ``act-te``
(temporal ensembling, inference only, sharing ``act``'s checkpoint), trained on 100 expert demos
from the ID region and evaluated on the ``@id`` streams. Training: ``baselines/act/training_act.py``;
checkpoints: :mod:`baselines.common.checkpoint`."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from baselines.act.configuration_act import ACTConfig
from baselines.act.modeling_act import ACTModel, TemporalEnsembler
from baselines.act.training_act import IMAGE_KEYS, check_cameras, image_tensor, train_act
from baselines.common.checkpoint import load_checkpoint, n_train_steps, progress_printer
from baselines.common.data import to_controller
from baselines.common.normalization import make_normalizer
from bench.contract import DemoRequest, EpisodeContext, Method, Profile, checkpoint_dir


class ACTPolicy:
    """Chunked execution: each query returns the whole (chunk_size, 7) chunk, executed in order
    (official ``query_frequency = num_queries``); with temporal ensembling the policy is queried
    every step and returns one ensembled action."""

    def __init__(self, cfg: ACTConfig, model: ACTModel, stats: dict):
        self.cfg, self.model = cfg, model.eval()
        self.norm = make_normalizer(stats)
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
        check_cameras(self.cfg)
        self.observations = ("proprio", *(IMAGE_KEYS[k] for k in self.cfg.cameras))

    def config(self) -> dict:
        return self.cfg.to_dict()

    def train_config(self) -> dict:
        return self.cfg.train_dict()

    def train(self, demos, task: str, profile: Profile) -> ACTPolicy:
        if demos is None:
            raise ValueError("ACT trains on demos; got none")
        directory = checkpoint_dir(self, task, demos.id, profile)
        n = n_train_steps(self.cfg.train_steps, profile)
        ckpt = load_checkpoint(directory, "act", self.train_config(), n)
        if ckpt is None:
            ckpt = train_act(self.cfg, demos, n, directory, progress_printer(self.name, task))
        return ACTPolicy.from_checkpoint(ckpt, self.cfg)


class ACTTemporalEnsemble(ACT):
    """ACT's variant with temporal ensembling (``imitate_episodes.py --temporal_agg``): queried every
    step, the overlapping chunks' actions averaged with weights exp(−m·i). Inference only, so it
    shares ACT's checkpoint (the same train group and training config)."""

    name = "act-te"
    description = "ACT with temporal ensembling (queried every step, exp(-m*i) weights); ACT's checkpoint"

    def __init__(self, config: ACTConfig | None = None):
        super().__init__(replace(config or ACTConfig(), temporal_ensemble=True))
