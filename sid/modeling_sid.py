"""SID's networks.

- :class:`SIDPolicyNet`, the egocentric execution policy (paper §III-D): a PointNet-style encoder
  over the segmented cloud (target ∪ hand, camera frame) with the gripper width and a task-key
  embedding; a conditional flow-matching head over action chunks (linear path, Euler integration);
  an ID-confidence head on the stop-gradient feature.
- :class:`FieldNet`, the object-centric motion field f_θ(x, k) (§III-B).

Actions are normalised outside the model (``Normalizer``, stats stored in the checkpoint).
"""

from __future__ import annotations

import math

import torch
from torch import nn


class PointEncoder(nn.Module):
    """Per-point MLP with LayerNorm (as DP3's encoder), max-pooled over the valid points."""

    def __init__(self, in_dim: int = 4, dims: tuple[int, ...] = (64, 128, 256)):
        super().__init__()
        layers: list[nn.Module] = []
        d = in_dim
        for h in dims:
            layers += [nn.Linear(d, h), nn.LayerNorm(h), nn.ReLU()]
            d = h
        self.mlp = nn.Sequential(*layers)
        self.out_dim = d

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = self.mlp(points)  # (B, N, d)
        h = h.masked_fill(~mask[..., None], float("-inf")).amax(dim=1)
        return torch.where(torch.isfinite(h), h, torch.zeros_like(h))  # a sample with no valid point → 0


def time_embedding(tau: torch.Tensor, dim: int = 32) -> torch.Tensor:
    half = dim // 2
    freqs = torch.exp(-math.log(1000.0) * torch.arange(half, dtype=torch.float32) / half)
    ang = tau[:, None] * freqs[None] * 100.0
    return torch.cat([ang.sin(), ang.cos()], dim=1)


def _mlp(d_in: int, hidden: int, layers: int, d_out: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    d = d_in
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.SiLU()]
        d = hidden
    mods.append(nn.Linear(d, d_out))
    return nn.Sequential(*mods)


class SIDPolicyNet(nn.Module):
    def __init__(self, n_tasks: int, horizon: int, action_dim: int, point_dims=(64, 128, 256), task_embed: int = 32,
                 hidden: int = 512, layers: int = 3, progress_dim: int = 0):
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        self.encoder = PointEncoder(4, tuple(point_dims))
        self.width = nn.Sequential(nn.Linear(1, 32), nn.ReLU())
        self.task = nn.Embedding(n_tasks, task_embed)
        # the progress input (sid/data.py: grasp odometry); 0 = the paper's o_t = (P_t, g_t) only
        self.progress = nn.Sequential(nn.Linear(progress_dim, 32), nn.ReLU()) if progress_dim else None
        self.cond_dim = self.encoder.out_dim + 32 + task_embed + (32 if progress_dim else 0)
        self.velocity = _mlp(horizon * action_dim + self.cond_dim + 32, hidden, layers, horizon * action_dim)
        self.id_head = _mlp(self.cond_dim, 128, 2, 1)

    def condition(self, points, mask, width, task, progress: torch.Tensor | None = None) -> torch.Tensor:
        parts = [self.encoder(points, mask), self.width(width[:, None] * 10.0), self.task(task)]
        if self.progress is not None:
            if progress is None:
                raise ValueError("this policy was built with a progress input; pass progress (B, progress_dim)")
            parts.append(self.progress(progress))
        return torch.cat(parts, dim=1)

    def denoise(self, a_tau: torch.Tensor, tau: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """D_θ(A^τ, τ, o, k): the network's estimate of the clean chunk A."""
        B = a_tau.shape[0]
        x = torch.cat([a_tau.reshape(B, -1), cond, time_embedding(tau)], dim=1)
        return self.velocity(x).reshape(B, self.horizon, self.action_dim)

    def velocity_of(self, a_tau: torch.Tensor, tau: torch.Tensor, cond: torch.Tensor,
                    clip: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """u_θ(A^τ, o, k, τ) = (D_θ − A^τ)/(1 − τ): on the linear path A^τ = (1−τ)A⁰ + τA this is
        A − A⁰ exactly when D_θ = A (the x-prediction parameterisation of the same velocity field).
        ``clip`` = (lo, hi) per action dimension bounds D_θ to the training data's range (as
        DDPM's ``clip_sample``), so a rollout state the policy never saw cannot ask for a jump."""
        d = self.denoise(a_tau, tau, cond)
        if clip is not None:
            d = torch.maximum(torch.minimum(d, clip[1]), clip[0])
        return (d - a_tau) / (1.0 - tau).clamp(min=1e-3)[:, None, None]

    def id_logit(self, cond: torch.Tensor) -> torch.Tensor:
        return self.id_head(cond.detach())[:, 0]  # stop-gradient: the head never shapes the encoder

    def flow_loss(self, cond: torch.Tensor, actions: torch.Tensor, weight: torch.Tensor, generator=None) -> torch.Tensor:
        """L_CFM = E‖u_θ(A^τ, o, k, τ) − (A − A⁰)‖² over the supervised entries (``weight`` (B, H,
        D) ∈ {0, 1}: the unpadded chunk steps, and the termination dimension everywhere), with
        u_θ − (A − A⁰) = (D_θ − A)/(1 − τ): we minimise E‖D_θ − A‖², L_CFM weighted by (1 − τ)².
        The plain velocity regression learned far slower on 2 cores (flow loss flat at ≈ 1.1 after
        1000 steps where the chunk regression reached 0.14 in 300; base seed 0, open_drawer)."""
        a0 = torch.randn(actions.shape, generator=generator)
        tau = torch.rand(actions.shape[0], generator=generator)
        a_tau = (1 - tau[:, None, None]) * a0 + tau[:, None, None] * actions
        err = (self.denoise(a_tau, tau, cond) - actions).pow(2)
        return (err * weight).sum() / weight.sum().clamp(min=1.0)

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, steps: int, generator=None,
               clip: tuple[torch.Tensor, torch.Tensor] | None = None, init: str = "noise") -> torch.Tensor:
        """Integrate dA/dτ = u_θ from A⁰ at τ = 0 to τ = 1 with ``steps`` Euler steps; A⁰ ~ N(0, I)
        (``init`` "noise") or A⁰ = 0, the noise's mode ("zero": no draw from ``generator``)."""
        shape = (cond.shape[0], self.horizon, self.action_dim)
        a = torch.zeros(shape) if init == "zero" else torch.randn(shape, generator=generator)
        return euler_integrate(lambda x, t: self.velocity_of(x, t, cond, clip), a, steps)


def euler_integrate(velocity, a0: torch.Tensor, steps: int) -> torch.Tensor:
    """Euler integration of dA/dτ = velocity(A, τ) over τ ∈ [0, 1]."""
    a = a0
    dt = 1.0 / steps
    for i in range(steps):
        tau = torch.full((a.shape[0],), i * dt)
        a = a + dt * velocity(a, tau)
    return a


class FieldNet(nn.Module):
    """f_θ(x, k): (p, rot6d) of T^c_obj and a field-key one-hot → the σ-normalised sliding step (6,)."""

    def __init__(self, n_keys: int, hidden: int = 256, layers: int = 3):
        super().__init__()
        self.n_keys = n_keys
        self.net = _mlp(9 + n_keys, hidden, layers, 6)

    def forward(self, p: torch.Tensor, r6: torch.Tensor, key: torch.Tensor) -> torch.Tensor:
        onehot = torch.nn.functional.one_hot(key, self.n_keys).float()
        return self.net(torch.cat([p, r6, onehot], dim=1))
