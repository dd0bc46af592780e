"""DP3's network, written after the official code (github.com/YanjieZe/3D-Diffusion-Policy,
``diffusion_policy_3d/``): the DP3 point encoder + state MLP (``model/vision/pointnet_extractor.py``),
the FiLM-conditioned Conv1D UNet (``model/diffusion/conditional_unet1d.py``), the training loss and
DDIM sampling of ``policy/dp3.py`` through ``diffusers``' ``DDIMScheduler``, the EMA of the weights
(diffusion_policy's ``EMAModel`` schedule) and a small torch farthest-point sampler (official:
``pytorch3d.ops.sample_farthest_points``). Normalisation of inputs and outputs is not in here
(``baselines.common.normalization`` keeps it apart, with the statistics in the checkpoint).
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler
from torch import nn

from baselines.dp3.configuration_dp3 import DP3Config


# ---------------------------------------------------------------------------------------------- FPS
def farthest_point_sample(points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices (B, k) of ``k`` farthest-point samples of each cloud in ``points`` (B, N, 3),
    starting from point 0 (pytorch3d's ``sample_farthest_points`` with ``random_start_point=False``).
    With fewer than ``k`` distinct points the remaining picks repeat already chosen points."""
    B, N, _ = points.shape
    pts = points.float()
    # per-axis planes and in-place updates: 7x faster than (pts - p).pow(2).sum(-1) on 512 clouds
    # of 1024 points (the 23k frames of a 100-demo set: ~20 s instead of ~140 s before step 1)
    axes = [pts[..., i].contiguous() for i in range(3)]
    idx = torch.zeros(B, k, dtype=torch.long, device=points.device)
    dist = torch.full((B, N), float("inf"), device=points.device)
    d, tmp = torch.empty_like(dist), torch.empty_like(dist)
    far = torch.zeros(B, dtype=torch.long, device=points.device)
    for i in range(k):
        idx[:, i] = far
        chosen = pts.gather(1, far[:, None, None].expand(-1, 1, 3))  # (B, 1, 3)
        torch.sub(axes[0], chosen[:, :, 0], out=d).mul_(d)
        for a in (1, 2):
            torch.sub(axes[a], chosen[:, :, a], out=tmp)
            d.addcmul_(tmp, tmp)
        torch.minimum(dist, d, out=dist)
        far = dist.argmax(-1)
    return idx


def fps(points: torch.Tensor, k: int, chunk: int = 512) -> torch.Tensor:
    """(B, k, 3) FPS subsets of (B, N, 3) clouds, computed ``chunk`` clouds at a time."""
    out = []
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk]
        out.append(torch.gather(p, 1, farthest_point_sample(p, k)[..., None].expand(-1, -1, p.shape[-1])))
    return torch.cat(out) if out else points[:, :k]


# ---------------------------------------------------------------------------------------------- encoder
class PointNetEncoderXYZ(nn.Module):
    """Per-point MLP (Linear-LayerNorm-ReLU) × 3, max-pool over points, projection Linear + LayerNorm."""

    def __init__(self, channels: tuple[int, ...], out_channels: int, use_layernorm: bool = True, final_norm: str = "layernorm"):
        super().__init__()
        layers, cin = [], 3
        for c in channels:
            layers += [nn.Linear(cin, c), nn.LayerNorm(c) if use_layernorm else nn.Identity(), nn.ReLU(inplace=True)]
            cin = c
        self.mlp = nn.Sequential(*layers)
        if final_norm == "layernorm":
            self.final_projection = nn.Sequential(nn.Linear(cin, out_channels), nn.LayerNorm(out_channels))
        elif final_norm == "none":
            self.final_projection = nn.Linear(cin, out_channels)
        else:
            raise ValueError(f"unknown final_norm {final_norm!r}")

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.final_projection(self.mlp(points).max(dim=1).values)


class DP3Encoder(nn.Module):
    """[point feature, state feature] per observation step (``DP3Encoder.forward``)."""

    def __init__(self, cfg: DP3Config):
        super().__init__()
        self.points = PointNetEncoderXYZ(tuple(cfg.point_channels), cfg.encoder_output_dim, cfg.use_layernorm, cfg.final_norm)
        sizes = list(cfg.state_mlp_size)
        layers, cin = [], cfg.state_dim
        for c in sizes[:-1]:  # create_mlp: hidden layers with ReLU, then a linear output layer
            layers += [nn.Linear(cin, c), nn.ReLU()]
            cin = c
        layers.append(nn.Linear(cin, sizes[-1]))
        self.state_mlp = nn.Sequential(*layers)
        self.out_dim = cfg.encoder_output_dim + sizes[-1]

    def forward(self, points: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.points(points), self.state_mlp(state)], dim=-1)


# ---------------------------------------------------------------------------------------------- Conv1D UNet
class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        f = torch.exp(torch.arange(half, device=t.device) * -(math.log(10000) / (half - 1)))
        x = t.float()[:, None] * f[None]
        return torch.cat([x.sin(), x.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d → GroupNorm → Mish."""

    def __init__(self, cin: int, cout: int, kernel: int, n_groups: int = 8):
        super().__init__(nn.Conv1d(cin, cout, kernel, padding=kernel // 2), nn.GroupNorm(n_groups, cout), nn.Mish())


class ConditionalResidualBlock1D(nn.Module):
    """Two Conv1d blocks; FiLM (per-channel scale and bias from the condition) after the first."""

    def __init__(self, cin: int, cout: int, cond_dim: int, kernel: int, n_groups: int):
        super().__init__()
        self.blocks = nn.ModuleList([Conv1dBlock(cin, cout, kernel, n_groups), Conv1dBlock(cout, cout, kernel, n_groups)])
        self.cout = cout
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * cout))
        self.residual_conv = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        out = self.blocks[0](x)
        film = self.cond_encoder(cond).reshape(len(cond), 2, self.cout, 1)
        out = film[:, 0] * out + film[:, 1]
        return self.blocks[1](out) + self.residual_conv(x)


class ConditionalUnet1D(nn.Module):
    """Diffusion Policy's Conv1D UNet as DP3 uses it (global condition, FiLM in down, mid and up
    blocks): input (B, T, input_dim), diffusion step (B,), global condition (B, cond)."""

    def __init__(self, input_dim: int, global_cond_dim: int, step_embed_dim: int, down_dims: tuple[int, ...], kernel: int,
                 n_groups: int):
        super().__init__()
        dsed = step_embed_dim
        self.diffusion_step_encoder = nn.Sequential(SinusoidalPosEmb(dsed), nn.Linear(dsed, 4 * dsed), nn.Mish(),
                                                    nn.Linear(4 * dsed, dsed))
        cond = dsed + global_cond_dim
        dims = [input_dim, *down_dims]
        in_out = list(zip(dims[:-1], dims[1:], strict=True))
        self.down_modules = nn.ModuleList()
        for i, (a, b) in enumerate(in_out):
            last = i >= len(in_out) - 1
            self.down_modules.append(nn.ModuleList([ConditionalResidualBlock1D(a, b, cond, kernel, n_groups),
                                                    ConditionalResidualBlock1D(b, b, cond, kernel, n_groups),
                                                    nn.Conv1d(b, b, 3, 2, 1) if not last else nn.Identity()]))
        mid = dims[-1]
        self.mid_modules = nn.ModuleList([ConditionalResidualBlock1D(mid, mid, cond, kernel, n_groups) for _ in range(2)])
        self.up_modules = nn.ModuleList()
        for i, (a, b) in enumerate(reversed(in_out[1:])):
            last = i >= len(in_out) - 1  # as the official code: never true, every up level upsamples
            self.up_modules.append(nn.ModuleList([ConditionalResidualBlock1D(2 * b, a, cond, kernel, n_groups),
                                                  ConditionalResidualBlock1D(a, a, cond, kernel, n_groups),
                                                  nn.ConvTranspose1d(a, a, 4, 2, 1) if not last else nn.Identity()]))
        start = down_dims[0]
        self.final_conv = nn.Sequential(Conv1dBlock(start, start, kernel, n_groups), nn.Conv1d(start, input_dim, 1))

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        x = sample.transpose(1, 2)
        t = timestep.expand(len(sample)) if timestep.dim() else timestep[None].expand(len(sample))
        feat = torch.cat([self.diffusion_step_encoder(t), global_cond], dim=-1)
        h = []
        for res1, res2, down in self.down_modules:
            x = res2(res1(x, feat), feat)
            h.append(x)
            x = down(x)
        for m in self.mid_modules:
            x = m(x, feat)
        for res1, res2, up in self.up_modules:
            x = torch.cat([x, h.pop()], dim=1)
            x = up(res2(res1(x, feat), feat))
        return self.final_conv(x).transpose(1, 2)


# ---------------------------------------------------------------------------------------------- DP3
def make_scheduler(cfg: DP3Config) -> DDIMScheduler:
    """The noise scheduler of ``config/dp3.yaml`` (diffusers' DDIM)."""
    return DDIMScheduler(num_train_timesteps=cfg.num_train_timesteps, beta_start=cfg.beta_start, beta_end=cfg.beta_end,
                         beta_schedule=cfg.beta_schedule, clip_sample=cfg.clip_sample, set_alpha_to_one=cfg.set_alpha_to_one,
                         steps_offset=cfg.steps_offset, prediction_type=cfg.prediction_type)


class DP3Model(nn.Module):
    """Encoder + UNet over normalised inputs: ``points`` (B, To, N, 3), ``state`` (B, To, S),
    ``actions`` (B, horizon, A)."""

    def __init__(self, cfg: DP3Config):
        super().__init__()
        if cfg.condition_type != "film":
            raise ValueError(f"only condition_type 'film' is implemented (DP3's default), not {cfg.condition_type!r}")
        self.cfg = cfg
        self.encoder = DP3Encoder(cfg)
        self.unet = ConditionalUnet1D(cfg.action_dim, self.encoder.out_dim * cfg.n_obs_steps, cfg.diffusion_step_embed_dim,
                                      tuple(cfg.down_dims), cfg.kernel_size, cfg.n_groups)

    def global_cond(self, points: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        B, To = state.shape[:2]
        f = self.encoder(points.reshape(B * To, *points.shape[2:]), state.reshape(B * To, -1))
        return f.reshape(B, -1)

    def compute_loss(self, points: torch.Tensor, state: torch.Tensor, actions: torch.Tensor, scheduler: DDIMScheduler,
                     generator: torch.Generator | None = None) -> torch.Tensor:
        """MSE of the denoiser's prediction (``prediction_type``: the clean sample or the noise)
        at a random diffusion step, over every step of the window (``DP3.compute_loss``)."""
        cond = self.global_cond(points, state)
        noise = torch.randn(actions.shape, generator=generator, device=actions.device)
        t = torch.randint(0, scheduler.config.num_train_timesteps, (len(actions),), generator=generator, device=actions.device)
        noisy = scheduler.add_noise(actions, noise, t)
        pred = self.unet(noisy, t, cond)
        kind = scheduler.config.prediction_type
        target = {"sample": actions, "epsilon": noise}.get(kind)
        if target is None:
            raise ValueError(f"unsupported prediction_type {kind!r}")
        return F.mse_loss(pred, target)

    @torch.no_grad()
    def sample(self, points: torch.Tensor, state: torch.Tensor, scheduler: DDIMScheduler, num_inference_steps: int,
               generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, horizon, A) normalised actions by DDIM from Gaussian noise drawn from ``generator``
        (``DP3.conditional_sample``; DDIM's η = 0, so the noise is the only randomness)."""
        cond = self.global_cond(points, state)
        traj = torch.randn((len(cond), self.cfg.horizon, self.cfg.action_dim), generator=generator, device=cond.device)
        scheduler.set_timesteps(num_inference_steps)
        for t in scheduler.timesteps:
            out = self.unet(traj, t.to(cond.device), cond)
            traj = scheduler.step(out, t, traj, generator=generator).prev_sample
        return traj


class EMA:
    """Exponential moving average of a model's weights with diffusion_policy's ``EMAModel``
    schedule: decay = 1 − (1 + step / inv_gamma)^−power, clamped to [min_value, max_value], 0 for
    the first update."""

    def __init__(self, model: nn.Module, power: float = 0.75, inv_gamma: float = 1.0, min_value: float = 0.0,
                 max_value: float = 0.9999, update_after_step: int = 0):
        self.averaged = copy.deepcopy(model).eval().requires_grad_(False)
        self.power, self.inv_gamma, self.min_value, self.max_value = power, inv_gamma, min_value, max_value
        self.update_after_step = update_after_step
        self.optimization_step = 0

    def decay(self, optimization_step: int) -> float:
        step = max(0, optimization_step - self.update_after_step - 1)
        if step <= 0:
            return 0.0
        value = 1 - (1 + step / self.inv_gamma) ** -self.power
        return max(self.min_value, min(value, self.max_value))

    @torch.no_grad()
    def step(self, model: nn.Module) -> None:
        d = self.decay(self.optimization_step)
        for ema_p, p in zip(self.averaged.parameters(), model.parameters(), strict=True):
            if p.requires_grad:
                ema_p.mul_(d).add_(p.detach(), alpha=1 - d)
            else:
                ema_p.copy_(p)
        for ema_b, b in zip(self.averaged.buffers(), model.buffers(), strict=True):
            ema_b.copy_(b)
        self.optimization_step += 1
