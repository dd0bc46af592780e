"""The training-side reader of demo sets: fixed-length windows (observation history, action
chunk, padding mask) over any recorded observation kind, with normalisation statistics computed
once per (demo set, keys) and stored beside the set. Normalisation is kept apart from the data:
the dataset yields raw values and :class:`Normalizer` maps them (LeRobot's split).
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from bench.atomic import write_json_atomic
from bench.contract import config_hash
from bench.demos import DemoSet
from tasks.geometry import rot6d

ACTION_FORMS = {
    # the pd_ee_pose action executed by the controller: xyz, Euler-XYZ (ManiSkill's), gripper
    "controller": 7,
    # T^{ee_t}_{target_t} as xyz + rot6d, then the gripper command and the termination flag (paper §III-D)
    "relative": 11,
}


def actions_of(group: h5py.Group, form: str) -> np.ndarray:
    """(T, d) actions of one trajectory group in the given form."""
    if form == "controller":
        return group["actions"][:].astype(np.float32)
    if form == "relative":
        sb = group["sid_bench"]
        rel = sb["rel_action"][:].astype(np.float64)
        return np.concatenate([rel[:, :3, 3], rot6d(rel[:, :3, :3]), sb["gripper_cmd"][:][:, None],
                               sb["terminate"][:][:, None].astype(np.float64)], axis=1).astype(np.float32)
    raise KeyError(f"unknown action form {form!r}; choose from {', '.join(ACTION_FORMS)}")


def trajectory_names(f: h5py.File) -> list[str]:
    """A demo file's trajectory groups in episode order (``traj_0``, ``traj_1``, … numerically)."""
    return sorted((k for k in f if k.startswith("traj_")), key=lambda k: int(k.split("_")[1]))


class DemoWindows(Dataset):
    """Windows over every step t of every demo: ``obs[key]`` (n_obs, ...) = steps t−n_obs+1..t
    (the first step repeated before the start), ``action`` (horizon, d) = steps t..t+horizon−1
    (the last step repeated past the end), ``pad`` (horizon,) bool true where repeated."""

    def __init__(self, demo_sets: DemoSet | Sequence[DemoSet], obs_keys: Sequence[str], action_form: str = "relative",
                 n_obs: int = 1, horizon: int = 16):
        self.sets = [demo_sets] if isinstance(demo_sets, DemoSet) else list(demo_sets)
        self.obs_keys, self.action_form, self.n_obs, self.horizon = list(obs_keys), action_form, n_obs, horizon
        if action_form not in ACTION_FORMS:
            raise KeyError(f"unknown action form {action_form!r}; choose from {', '.join(ACTION_FORMS)}")
        self.episodes: list[dict[str, np.ndarray]] = []
        for ds in self.sets:
            with h5py.File(ds.h5, "r") as f:
                for name in trajectory_names(f):
                    g = f[name]
                    ep = {k: g["sid_bench"][k][:] for k in self.obs_keys}
                    ep["action"] = actions_of(g, action_form)
                    self.episodes.append(ep)
        self.index = [(e, t) for e, ep in enumerate(self.episodes) for t in range(len(ep["action"]))]
        self.stats = self._stats()

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict:
        e, t = self.index[i]
        ep = self.episodes[e]
        T = len(ep["action"])
        hist = np.clip(np.arange(t - self.n_obs + 1, t + 1), 0, T - 1)
        fut = np.arange(t, t + self.horizon)
        out = {"obs": {k: torch.from_numpy(np.asarray(ep[k][hist], dtype=np.float32)) for k in self.obs_keys},
               "action": torch.from_numpy(ep["action"][np.clip(fut, 0, T - 1)]),
               "pad": torch.from_numpy(fut >= T), "episode": e, "t": t}
        return out

    def _stats(self) -> dict:
        """Per-dimension mean/std/min/max of the actions and of every vector-valued obs key,
        computed once and stored with the (first) demo set, keyed by the keys and action form."""
        key = config_hash({"sets": [d.id for d in self.sets], "obs": sorted(self.obs_keys), "action": self.action_form})
        path = self.sets[0].path / f"stats-{key}.json"
        if path.exists():
            return json.loads(path.read_text())
        stats = {k: _running_stats(ep[k] for ep in self.episodes) for k in [*self.obs_keys, "action"]}
        write_json_atomic(path, stats, indent=None)
        return stats


def _running_stats(arrays) -> dict:
    """Per-dimension mean/std/min/max over episodes' (T, ...) arrays, one episode at a time in
    float64 (100 demos' images at once would be ≈ 9 GB). Arrays of more than 64 values per step
    (point clouds, images) get one statistic per coordinate channel (their last axis, 3)."""
    n, s1, s2, lo, hi = 0, 0.0, 0.0, None, None
    for a in arrays:
        x = np.asarray(a, dtype=np.float64).reshape(len(a), -1)
        if x.shape[1] > 64:
            x = x.reshape(-1, 3)
        n += len(x)
        s1, s2 = s1 + x.sum(0), s2 + np.square(x).sum(0)
        lo = x.min(0) if lo is None else np.minimum(lo, x.min(0))
        hi = x.max(0) if hi is None else np.maximum(hi, x.max(0))
    mean = s1 / n
    std = np.sqrt(np.maximum(s2 / n - mean**2, 0.0))
    return {"mean": mean.tolist(), "std": std.tolist(), "min": lo.tolist(), "max": hi.tolist()}


class Normalizer:
    """Maps values to zero mean / unit std per dimension with a dataset's stats (and back)."""

    def __init__(self, stats: dict, eps: float = 1e-6):
        self.stats = {k: {s: torch.tensor(v[s], dtype=torch.float32) for s in ("mean", "std")} for k, v in stats.items()}
        self.eps = eps

    def normalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        s = self.stats[key]
        return (x - s["mean"]) / (s["std"] + self.eps)

    def unnormalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        s = self.stats[key]
        return x * (s["std"] + self.eps) + s["mean"]
