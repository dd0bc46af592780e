"""SID as benchmark methods: ``sid-open`` (Alg. 1) and ``sid-closed`` (Alg. 2), trained once from 2
ID-region demos per task and sharing that checkpoint (docs/design.md §9).

Training (``bench train --method sid-closed --task T``) fits the motion field and the policy with
its ID head (sid/training.py) and writes ``<cache>/checkpoints/sid/<task>-<key>/`` with
``model.pt`` (weights), ``meta.json`` (the train config, the demo set, Ω, X_demo, the action
normalisation, the camera and the visibility references) and ``curves.json`` (loss curves).
A checkpoint whose meta does not match the method's train config and demo set is refused.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import tasks
from bench.contract import DemoRequest, EpisodeContext, Method, Profile, checkpoint_dir
from bench.dataset import Normalizer
from sid.configuration_sid import SIDConfig
from sid.data import Augmenter, gripper_levels, load_frames, policy_input
from sid.modeling_sid import FieldNet, SIDPolicyNet
from sid.perception import Canonicaliser
from sid.pipeline import BINARY_LEVELS, SIDController
from sid.training import Omega, build_policy, demo_states, field_input, fit_omega, ood_start_views, train_field, train_policy


class CheckpointMismatch(Exception):
    pass


class SIDModel:
    """The trained artefacts of one (task, demo set, train config)."""

    def __init__(self, meta: dict, field: FieldNet, policy: SIDPolicyNet):
        self.meta, self.field, self.policy = meta, field, policy
        self.omega = [Omega.from_dict(o) for o in meta["omega"]]
        self.norm = Normalizer(meta["action_stats"])
        a = meta["action_stats"]["action"]
        lo, hi = np.asarray(a["min"]), np.asarray(a["max"])
        margin = 0.05 * (hi - lo)  # a little past the sampled training range
        self.clip = tuple(self.norm.normalize("action", torch.tensor(v, dtype=torch.float32)) for v in (lo - margin, hi + margin))
        self.field.eval()
        self.policy.eval()

    def field_step(self, x: np.ndarray, stage: int) -> np.ndarray:
        p, r6 = field_input(x[None], self.omega, np.array([stage]), self.meta["train_config"]["sigma_p"])
        with torch.no_grad():
            return self.field(p, r6, torch.tensor([stage]))[0].numpy().astype(np.float64)


def _save(path: Path, meta: dict, field: FieldNet, policy: SIDPolicyNet, curves: dict) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.mkdir(parents=True, exist_ok=True)
    torch.save({"field": field.state_dict(), "policy": policy.state_dict()}, tmp / "model.pt")
    (tmp / "meta.json").write_text(json.dumps(meta))
    (tmp / "curves.json").write_text(json.dumps(curves))
    if path.exists():  # another process finished first: keep theirs
        import shutil

        shutil.rmtree(tmp)
        return
    tmp.rename(path)


def _nets(meta: dict, cfg: SIDConfig) -> tuple[FieldNet, SIDPolicyNet]:
    n = len(meta["stage_keys"])
    return FieldNet(n, cfg.field_hidden, cfg.field_layers), build_policy(n, cfg)


def load_model(path: Path, cfg: SIDConfig, demo_set: str) -> SIDModel:
    meta = json.loads((path / "meta.json").read_text())
    if meta.get("train_config") != json.loads(json.dumps(cfg.train_dict())) or meta.get("demo_set") != demo_set:
        raise CheckpointMismatch(f"checkpoint {path} was trained with another config or demo set "
                                 f"({meta.get('demo_set')}); delete it or train again")
    field, policy = _nets(meta, cfg)
    state = torch.load(path / "model.pt", weights_only=True)
    try:
        field.load_state_dict(state["field"])
        policy.load_state_dict(state["policy"])
    except RuntimeError as e:  # same config, other network code (an older checkpoint of this config)
        first = str(e).strip().splitlines()[-1].strip()
        raise CheckpointMismatch(f"checkpoint {path} does not fit this code's networks ({first}); delete it or "
                                 "train again") from None
    return SIDModel(meta, field, policy)


def _log_stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)  # training chatter never mixes into a command's stdout (`--json`)


def train_sid(demos, task: str, cfg: SIDConfig, profile: Profile, log=_log_stderr) -> dict:
    """Train field + policy + ID head from a demo set; returns the meta dict and the nets."""
    info = tasks.get_task(task)
    stage_keys = [s.object_key for s in info.env_cls.stages]
    task_keys = [s.task_key for s in info.env_cls.stages]
    seed = (int(demos.meta.get("seed", 0)) if hasattr(demos, "meta") else 0) + 1000 * cfg.train_seed
    rng = np.random.default_rng(seed)
    t0 = time.time()
    frames = load_frames(demos.h5, stage_keys)
    views, cam = ood_start_views(task, sorted(set(stage_keys)), cfg.omega_ood_views)
    X_demo = [demo_states(frames, s) for s in range(len(stage_keys))]
    omega = [fit_omega(np.concatenate([X_demo[s], views[k]]), cfg.omega_margin_p, cfg.omega_margin_r,
                       X_demo[s][:, :3, 3].mean(0)) for s, k in enumerate(stage_keys)]
    symmetries = [info.env_cls.symmetries[k] for k in stage_keys]
    scale = max(profile.train_scale, 0.0)
    field, field_curve = train_field(X_demo, omega, symmetries, cfg, max(20, int(cfg.field_train_steps * scale)), rng, log)
    t_field = time.time() - t0
    aug = Augmenter(frames, cfg, np.asarray(cam["K"]), cam["size"], cam["near"], cam["far"], rng)
    policy, _, stats, policy_curve = train_policy(aug, len(stage_keys), cfg, max(20, int(cfg.train_steps * scale)), seed, log)
    refs = {}
    for k in set(stage_keys):
        i = frames.labels.index(k)
        n_ref = float(np.mean([c[i] for c in frames.first_counts]))
        z_ref = float(np.mean([o[0, i, 2, 3] for o in frames.obj_in_cam]))
        refs[k] = (n_ref, z_ref)
    meta = {"task": task, "demo_set": demos.id, "train_config": cfg.train_dict(), "stage_keys": stage_keys,
            "task_keys": task_keys, "symmetries": symmetries, "omega": [o.to_dict() for o in omega],
            "X_demo": [x.tolist() for x in X_demo], "action_stats": stats, "camera": cam, "refs": refs,
            "frames": int(len(frames.t)), "train_s": {"field": round(t_field, 1), "total": round(time.time() - t0, 1)},
            "profile": [profile.name, profile.train_scale]}
    return {"meta": json.loads(json.dumps(meta)), "field": field, "policy": policy,
            "curves": {"field": field_curve, "policy": policy_curve}}


class SIDPolicy:
    """One episode's SID: canonicalisation, the controller of the chosen pipeline, the nets."""

    def __init__(self, model: SIDModel, cfg: SIDConfig, closed: bool, field_on: bool = True,
                 grip_levels: tuple[float, ...] = BINARY_LEVELS):
        self.model, self.cfg, self.closed, self.field_on = model, cfg, closed, field_on
        self.grip_levels = grip_levels
        self.ctrl: SIDController | None = None
        self.canon: Canonicaliser | None = None
        self._cache: tuple | None = None

    @property
    def refs(self) -> dict[str, tuple[float, float]]:
        """Object key → (n_ref points, z_ref) of its view in the demos' first frame (the visible fraction's reference)."""
        return {k: tuple(v) for k, v in self.model.meta["refs"].items()}

    def reset(self, episode: EpisodeContext) -> None:
        self.rng = episode.rng
        self.gen = torch.Generator().manual_seed(int(episode.rng.integers(2**31)))
        models = episode.object_model if self.cfg.perception == "icp" else None
        self.canon = Canonicaliser(self.refs, episode.corrupt_segmentation, episode.rng, self.cfg.perception,
                                   models=models, lookalike_of=episode.lookalike_of)
        field_fn = self.model.field_step if self.field_on else (lambda x, s: np.zeros(6))
        self.ctrl = SIDController(self.cfg, self.closed, self.model.meta["stage_keys"], self.canon, field_fn,
                                  self._chunk, self._p_id, self.grip_levels)
        self._cache = None

    def encode(self, c, width: float, stage: int, progress: np.ndarray, rng: np.random.Generator) -> torch.Tensor:
        """The policy's conditioning feature of one canonical observation (points sampled from ``rng``)."""
        pts, mask = policy_input(c.target, c.hand, self.cfg, rng)
        with torch.no_grad():
            return self.model.policy.condition(torch.from_numpy(pts), torch.from_numpy(mask),
                                               torch.tensor([width], dtype=torch.float32), torch.tensor([stage]),
                                               torch.from_numpy(progress)[None])

    def p_id(self, cond: torch.Tensor) -> float:
        with torch.no_grad():
            return float(torch.sigmoid(self.model.policy.id_logit(cond))[0])

    def _cond(self, c, width: float, stage: int, progress: np.ndarray) -> torch.Tensor:
        if self._cache is not None and self._cache[0] is c and np.array_equal(self._cache[1], progress):
            return self._cache[2]  # p_ID and the chunk of one observation share the encoder pass
        cond = self.encode(c, width, stage, progress, self.rng)
        self._cache = (c, progress, cond)
        return cond

    def _p_id(self, c, width: float, stage: int, progress: np.ndarray) -> float:
        return self.p_id(self._cond(c, width, stage, progress))

    def _chunk(self, c, width: float, stage: int, progress: np.ndarray) -> np.ndarray:
        a = self.model.policy.sample(self._cond(c, width, stage, progress), self.cfg.flow_steps, generator=self.gen,
                                     clip=self.model.clip, init=self.cfg.flow_init)
        return self.model.norm.unnormalize("action", a)[0].numpy().astype(np.float64)

    def act(self, obs: dict) -> dict:
        return self.ctrl.act(obs)

    def episode_stats(self) -> dict:
        out = self.ctrl.stats.to_dict()
        if self.canon.corruptor is not None:
            out.update(self.canon.corruptor.events)
        if self.canon.icp is not None:
            out.update(self.canon.icp.events)
        out.update(self.canon.pose_error_stats())
        return out


class _SID(Method):
    observations = ("wrist_cloud", "proprio", "object_poses")
    demos = DemoRequest(2, "id")
    eval_streams = ("id", "workspace")
    train_group = "sid"
    closed: bool = True
    field_on: bool = True
    overrides: dict = {}

    def __init__(self):
        self.cfg = replace(SIDConfig(), **self.overrides)

    @property
    def perception(self) -> str:  # noqa: D401 — recorded in every episode
        return self.cfg.perception

    def config(self) -> dict:
        return {**self.cfg.to_dict(), "closed": self.closed, "field_on": self.field_on}

    def train_config(self) -> dict:
        return self.cfg.train_dict()

    def train(self, demos, task: str, profile: Profile) -> SIDPolicy:
        if demos is None:
            raise ValueError("SID trains on demos; got none")
        path = checkpoint_dir(self, task, demos.id, profile)
        if not (path / "meta.json").exists():
            out = train_sid(demos, task, self.cfg, profile)
            _save(path, out["meta"], out["field"], out["policy"], out["curves"])
        levels = gripper_levels(demos.h5) if self.cfg.gripper_levels == "demos" else BINARY_LEVELS
        return SIDPolicy(load_model(path, self.cfg, demos.id), self.cfg, self.closed, self.field_on, levels)


class SIDOpen(_SID):
    name = "sid-open"
    description = "SID open-loop (Alg. 1): motion field until converged, then the egocentric policy"
    closed = False
    # SIDConfig.term_from: the closed loop's rule, not measured open-loop; SIDConfig.stage_start_field:
    # the open loop always slides first, and False keeps it out of sid-open's hash; recovery_turns: the
    # held-object turn was measured closed-loop only (the open loop's Recovery is a field-mode dropout)
    overrides = {"term_from": "first", "stage_start_field": False, "recovery_turns": (), "recovery_turns_when": "always"}


class SIDClosed(_SID):
    name = "sid-closed"
    description = "SID closed-loop (Alg. 2): p_ID / pose-score routing between policy, field and Recovery"
    closed = True


class SIDClosedICP(_SID):
    name = "sid-closed-icp"
    description = "SID closed-loop with the icp pose estimator (ICP on the segment) instead of the noisy oracle"
    overrides = {"perception": "icp"}


# ---------------------------------------------------------------- ablations (issue 5; paper Appendix A)
class SIDClosedNoAug(_SID):
    name = "sid-closed-noaug"
    description = "ablation: SID closed-loop trained without egocentric augmentation (the 2 demos only)"
    overrides = {"n_aug_trajectories": 0}


class SIDOpenNoAug(SIDOpen):
    name = "sid-open-noaug"
    description = "ablation: SID open-loop trained without egocentric augmentation (shares sid-closed-noaug's checkpoint)"
    # the open loop has no p_ID rerouting: it shows what the augmentation buys a policy that nothing
    # hands back to the field once it drifts (the closed loop's p_ID retries hide part of it)
    overrides = {**SIDOpen.overrides, "n_aug_trajectories": 0}


class SIDClosedNoField(_SID):
    name = "sid-closed-nofield"
    description = "ablation: SID closed-loop with the motion field switched off (the policy starts at the look pose)"
    field_on = False


class SIDClosedNoProgress(_SID):
    name = "sid-closed-noprogress"
    description = "ablation: SID closed-loop with the paper's policy input only (no grasp odometry; SIDConfig.progress_input)"
    overrides = {"progress_input": "none"}
