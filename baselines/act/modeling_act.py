"""ACT's network (the CVAE of Zhao et al. 2023), written after the official ``detr/models`` of
github.com/tonyzhaozh/act; batch-first tensors throughout. Normalisation of inputs and outputs is
not in here (``baselines.common.normalization`` keeps it apart, with the statistics in the checkpoint).

- CVAE encoder (training only): a transformer encoder over ``[CLS, proprio, a_1..a_K]`` with a
  fixed sinusoidal position table and the chunk's padding as key padding mask; the CLS output gives
  (μ, log σ²) of the style variable z (``DETRVAE.forward``, ``is_training`` branch).
- Decoder: a ResNet-18 over each camera image → feature map → 1 × 1 projection to tokens with a
  2-D sinusoidal position embedding (``position_encoding.PositionEmbeddingSine``, normalised); a
  transformer encoder over ``[z, proprio, image tokens]`` (learned position embeddings for the two
  extra tokens); a transformer decoder with K learned queries; a linear action head.
- Loss: L1 over the non-padded steps of the chunk + β·KL(q(z | a, s) ‖ N(0, I)) (``policy.py``).
- Inference: z = 0 (the prior's mean).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from baselines.act.configuration_act import ACTConfig


# ---------------------------------------------------------------------------------------------- backbone
def _norm2d(channels: int, kind: str) -> nn.Module:
    if kind == "group":
        return nn.GroupNorm(max(1, channels // 16), channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    raise ValueError(f"unknown backbone_norm {kind!r}; choose 'group' or 'batch'")


class BasicBlock(nn.Module):
    """ResNet's basic block (two 3 × 3 convolutions and a shortcut), as in ResNet-18."""

    def __init__(self, cin: int, cout: int, stride: int, norm: str):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = _norm2d(cout, norm)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = _norm2d(cout, norm)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), _norm2d(cout, norm))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return F.relu(out + (x if self.down is None else self.down(x)))


class ResNet18(nn.Module):
    """ResNet-18's layout (stem 7 × 7/2 + max-pool, four stages of two basic blocks, strides
    1-2-2-2) returning the last stage's feature map (stride 32), as ACT's backbone does
    (``backbone.py``: ``return_layers = {'layer4': '0'}``). ``width`` is the stem's channel count
    (64 in ResNet-18)."""

    def __init__(self, width: int = 64, norm: str = "group"):
        super().__init__()
        w = width
        self.stem = nn.Sequential(nn.Conv2d(3, w, 7, 2, 3, bias=False), _norm2d(w, norm), nn.ReLU(inplace=True),
                                  nn.MaxPool2d(3, 2, 1))
        stages, cin = [], w
        for i, stride in enumerate((1, 2, 2, 2)):
            cout = w * 2**i
            stages.append(nn.Sequential(BasicBlock(cin, cout, stride, norm), BasicBlock(cout, cout, 1, norm)))
            cin = cout
        self.stages = nn.Sequential(*stages)
        self.num_channels = cin
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.stages(self.stem(x))


# ---------------------------------------------------------------------------------------------- position embeddings
def sine_position_embedding_2d(h: int, w: int, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """(h·w, dim) DETR sine embedding of a feature map's grid, normalised to (0, 2π]
    (``PositionEmbeddingSine(dim // 2, normalize=True)``): the first half encodes y, the second x."""
    npf = dim // 2
    y = torch.arange(1, h + 1, dtype=torch.float32)[:, None].expand(h, w)
    x = torch.arange(1, w + 1, dtype=torch.float32)[None, :].expand(h, w)
    eps, scale = 1e-6, 2 * math.pi
    y = y / (h + eps) * scale
    x = x / (w + eps) * scale
    dim_t = temperature ** (2 * (torch.arange(npf, dtype=torch.float32) // 2) / npf)
    px, py = x[..., None] / dim_t, y[..., None] / dim_t
    px = torch.stack((px[..., 0::2].sin(), px[..., 1::2].cos()), dim=-1).flatten(-2)
    py = torch.stack((py[..., 0::2].sin(), py[..., 1::2].cos()), dim=-1).flatten(-2)
    return torch.cat((py, px), dim=-1).reshape(h * w, dim)


def sinusoid_table(n_position: int, dim: int) -> torch.Tensor:
    """(n, dim) the fixed 1-D sinusoid table of the CVAE encoder (``get_sinusoid_encoding_table``)."""
    pos = np.arange(n_position)[:, None]
    j = np.arange(dim)[None, :]
    table = pos / np.power(10000, 2 * (j // 2) / dim)
    table[:, 0::2] = np.sin(table[:, 0::2])
    table[:, 1::2] = np.cos(table[:, 1::2])
    return torch.tensor(table, dtype=torch.float32)


# ---------------------------------------------------------------------------------------------- transformer (DETR style)
class EncoderLayer(nn.Module):
    """DETR's encoder layer: the position embedding is added to queries and keys only."""

    def __init__(self, d: int, nhead: int, ff: int, dropout: float, pre_norm: bool):
        super().__init__()
        self.attn = nn.MultiheadAttention(d, nhead, dropout=dropout, batch_first=True)
        self.lin1, self.lin2 = nn.Linear(d, ff), nn.Linear(ff, d)
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop, self.drop1, self.drop2 = nn.Dropout(dropout), nn.Dropout(dropout), nn.Dropout(dropout)
        self.pre_norm = pre_norm

    def forward(self, x: torch.Tensor, pos: torch.Tensor | None, pad: torch.Tensor | None = None) -> torch.Tensor:
        h = self.norm1(x) if self.pre_norm else x
        q = h if pos is None else h + pos
        x = x + self.drop1(self.attn(q, q, h, key_padding_mask=pad, need_weights=False)[0])
        if not self.pre_norm:
            x = self.norm1(x)
        h = self.norm2(x) if self.pre_norm else x
        x = x + self.drop2(self.lin2(self.drop(F.relu(self.lin1(h)))))
        return x if self.pre_norm else self.norm2(x)


class DecoderLayer(nn.Module):
    """DETR's decoder layer: self-attention over the queries, cross-attention into the memory."""

    def __init__(self, d: int, nhead: int, ff: int, dropout: float, pre_norm: bool):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, nhead, dropout=dropout, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(d, nhead, dropout=dropout, batch_first=True)
        self.lin1, self.lin2 = nn.Linear(d, ff), nn.Linear(ff, d)
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop, self.drop1, self.drop2, self.drop3 = (nn.Dropout(dropout) for _ in range(4))
        self.pre_norm = pre_norm

    def forward(self, tgt: torch.Tensor, memory: torch.Tensor, pos: torch.Tensor, query_pos: torch.Tensor) -> torch.Tensor:
        h = self.norm1(tgt) if self.pre_norm else tgt
        q = h + query_pos
        tgt = tgt + self.drop1(self.self_attn(q, q, h, need_weights=False)[0])
        if not self.pre_norm:
            tgt = self.norm1(tgt)
        h = self.norm2(tgt) if self.pre_norm else tgt
        tgt = tgt + self.drop2(self.cross_attn(h + query_pos, memory + pos, memory, need_weights=False)[0])
        if not self.pre_norm:
            tgt = self.norm2(tgt)
        h = self.norm3(tgt) if self.pre_norm else tgt
        tgt = tgt + self.drop3(self.lin2(self.drop(F.relu(self.lin1(h)))))
        return tgt if self.pre_norm else self.norm3(tgt)


def _encoder(cfg: ACTConfig, n_layers: int) -> nn.ModuleList:
    return nn.ModuleList(EncoderLayer(cfg.hidden_dim, cfg.nheads, cfg.dim_feedforward, cfg.dropout, cfg.pre_norm)
                         for _ in range(n_layers))


# ---------------------------------------------------------------------------------------------- the CVAE
class ACTModel(nn.Module):
    """The ACT CVAE over normalised inputs: ``state`` (B, S), ``images`` (B, n_cam, 3, H, W)
    normalised, training targets ``actions`` (B, K, A) with ``pad`` (B, K) true where padded."""

    def __init__(self, cfg: ACTConfig):
        super().__init__()
        self.cfg = cfg
        d, K = cfg.hidden_dim, cfg.chunk_size
        # CVAE encoder
        self.cls_embed = nn.Embedding(1, d)
        self.vae_action_proj = nn.Linear(cfg.action_dim, d)
        self.vae_state_proj = nn.Linear(cfg.state_dim, d)
        self.vae_encoder = _encoder(cfg, cfg.vae_enc_layers)
        self.vae_encoder_norm = nn.LayerNorm(d) if cfg.pre_norm else nn.Identity()
        self.latent_proj = nn.Linear(d, 2 * cfg.latent_dim)
        self.register_buffer("vae_pos", sinusoid_table(K + 2, d)[None], persistent=False)
        # decoder: backbones, tokens, transformer
        n_backbones = 1 if cfg.shared_backbone else len(cfg.cameras)
        self.backbones = nn.ModuleList(ResNet18(cfg.backbone_width, cfg.backbone_norm) for _ in range(n_backbones))
        self.input_proj = nn.Conv2d(self.backbones[0].num_channels, d, 1)
        self.state_proj = nn.Linear(cfg.state_dim, d)
        self.latent_out_proj = nn.Linear(cfg.latent_dim, d)
        self.additional_pos_embed = nn.Embedding(2, d)  # for the latent and proprio tokens
        self.encoder = _encoder(cfg, cfg.enc_layers)
        self.encoder_norm = nn.LayerNorm(d) if cfg.pre_norm else nn.Identity()
        self.decoder = nn.ModuleList(DecoderLayer(d, cfg.nheads, cfg.dim_feedforward, cfg.dropout, cfg.pre_norm)
                                     for _ in range(cfg.dec_layers))
        self.decoder_norm = nn.LayerNorm(d)
        self.query_embed = nn.Embedding(K, d)
        self.action_head = nn.Linear(d, cfg.action_dim)
        # official Transformer._reset_parameters: xavier on the (encoder-decoder) transformer's matrices
        for mod in (self.encoder, self.decoder):
            for p in mod.parameters():
                if p.dim() > 1:
                    nn.init.xavier_uniform_(p)

    def encode_latent(self, state: torch.Tensor, actions: torch.Tensor, pad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(μ, log σ²) of q(z | state, action chunk); padded steps are masked out of the attention."""
        B = state.shape[0]
        tokens = torch.cat([self.cls_embed.weight[None].expand(B, 1, -1), self.vae_state_proj(state)[:, None],
                            self.vae_action_proj(actions)], dim=1)
        mask = torch.cat([torch.zeros(B, 2, dtype=torch.bool, device=pad.device), pad], dim=1)
        x = tokens
        for layer in self.vae_encoder:
            x = layer(x, self.vae_pos, mask)
        info = self.latent_proj(self.vae_encoder_norm(x)[:, 0])
        return info[:, :self.cfg.latent_dim], info[:, self.cfg.latent_dim:]

    def image_tokens(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, n_cam·h·w, d) tokens and their (n_cam·h·w, d) position embedding."""
        B, n_cam = images.shape[:2]
        if len(self.backbones) == 1:  # one call on all cameras' images (GroupNorm is per image: the same as one each)
            f = self.input_proj(self.backbones[0](images.flatten(0, 1))).unflatten(0, (B, n_cam))
        else:
            f = torch.stack([self.input_proj(bb(images[:, i])) for i, bb in enumerate(self.backbones)], dim=1)
        _, _, d, h, w = f.shape  # (B, n_cam, d, h, w)
        pos = sine_position_embedding_2d(h, w, d, self.cfg.pos_temperature).to(f)
        return f.flatten(3).transpose(2, 3).flatten(1, 2), pos.repeat(n_cam, 1)

    def forward(self, state: torch.Tensor, images: torch.Tensor, actions: torch.Tensor | None = None,
                pad: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        B = state.shape[0]
        if actions is not None:
            if pad is None:
                pad = torch.zeros(actions.shape[:2], dtype=torch.bool, device=actions.device)
            mu, logvar = self.encode_latent(state, actions, pad)
            z = mu + (0.5 * logvar).exp() * torch.randn_like(mu)
        else:
            mu = logvar = None
            z = torch.zeros(B, self.cfg.latent_dim, device=state.device)
        img, img_pos = self.image_tokens(images)
        src = torch.cat([self.latent_out_proj(z)[:, None], self.state_proj(state)[:, None], img], dim=1)
        pos = torch.cat([self.additional_pos_embed.weight, img_pos], dim=0)[None]
        memory = src
        for layer in self.encoder:
            memory = layer(memory, pos)
        memory = self.encoder_norm(memory)
        query_pos = self.query_embed.weight[None]
        tgt = torch.zeros(B, self.cfg.chunk_size, self.cfg.hidden_dim, device=state.device)
        for layer in self.decoder:
            tgt = layer(tgt, memory, pos, query_pos)
        return self.action_head(self.decoder_norm(tgt)), mu, logvar


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(μ, σ²) ‖ N(0, I)) summed over the latent, averaged over the batch (``policy.kl_divergence``)."""
    return (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp())).sum(1).mean()


def act_loss(model: ACTModel, state: torch.Tensor, images: torch.Tensor, actions: torch.Tensor, pad: torch.Tensor,
             kl_weight: float) -> dict[str, torch.Tensor]:
    """``l1`` (padded steps of the chunk masked out, mean over all entries as ``ACTPolicy.__call__``),
    ``kl`` and ``loss = l1 + kl_weight · kl``."""
    a_hat, mu, logvar = model(state, images, actions, pad)
    l1 = (F.l1_loss(a_hat, actions, reduction="none") * (~pad).unsqueeze(-1)).mean()
    kl = kl_divergence(mu, logvar)
    return {"l1": l1, "kl": kl, "loss": l1 + kl_weight * kl}


class TemporalEnsembler:
    """ACT's temporal ensembling (``imitate_episodes.eval_bc`` with ``--temporal_agg``): the policy
    is queried every step; the action for step t averages every chunk's prediction for t with
    weights exp(−m·i), i = 0 the oldest prediction."""

    def __init__(self, m: float):
        self.m = m
        self.chunks: list[tuple[int, np.ndarray]] = []  # (start step, (K, A) chunk)

    def reset(self) -> None:
        self.chunks = []

    def add(self, t: int, chunk: np.ndarray) -> None:
        self.chunks.append((t, np.asarray(chunk)))
        self.chunks = [(s, c) for s, c in self.chunks if s + len(c) > t]

    def action(self, t: int) -> np.ndarray:
        preds = [c[t - s] for s, c in self.chunks if s <= t < s + len(c)]  # oldest first
        if not preds:
            raise ValueError(f"no chunk covers step {t}")
        w = np.exp(-self.m * np.arange(len(preds)))
        w /= w.sum()
        return (np.stack(preds) * w[:, None]).sum(0)
