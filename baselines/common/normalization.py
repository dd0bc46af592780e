"""Normalisation statistics of the trained baselines. Statistics are computed from the demos at
training time, stored in the checkpoint with the weights and applied through
:class:`bench.dataset.Normalizer` (the one normaliser SID uses too), so the networks never hold them.

Two kinds, each after its official code: mean/std with a clipped std (ACT, ``utils.py
get_norm_stats``) and min/max limits mapped to [-1, 1] (DP3, diffusion_policy's
``LinearNormalizer`` in mode ``limits``). Both are stored as ``{"mean", "std", "min", "max"}`` per
key, so one :class:`~bench.dataset.Normalizer` (``eps = 0``) applies either."""

from __future__ import annotations

import numpy as np

from bench.dataset import Normalizer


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


def make_normalizer(stats: dict) -> Normalizer:
    """The normaliser of a checkpoint's ``stats``, without an epsilon (ACT clips the std from below,
    the limits give a flat dimension a scale of 1)."""
    return Normalizer(stats, eps=0.0)
