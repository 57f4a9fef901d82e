# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The denoiser (paper section 3.4): DiT blocks with cross-attention and AdaLN-Zero.

In every block the noisy post-stow tokens self-attend, cross-attend to the condition tokens
(queries = noisy tokens, keys/values = condition tokens) and pass an MLP; each of the three
sub-layers is shifted, scaled and gated by xi = Psi_t + Psi_place + Psi_push through AdaLN,
zero-initialized so that every block starts as the identity. Attention is packed
(forest_model.world.attention): tokens of all stows in one sequence, no padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from forest_model.world.attention import PackedLayout, packed_attention
from forest_model.world.batch import StowBatch
from forest_model.world.config import WorldConfig
from forest_model.world.embeddings import IntentEmbedder, TimestepEmbedder
from forest_model.world.tokens import StowTokenizer, unpatchify

__all__ = ['DiTBlock', 'DiTContext', 'FinalLayer', 'ForestDiT', 'count_parameters', 'modulate']


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """x * (1 + scale) + shift, in one fused op."""
    return torch.addcmul(shift, x, 1 + scale)


class PackedSelfAttention(nn.Module):
    def __init__(self, d: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)

    def forward(self, x: torch.Tensor, layout: PackedLayout) -> torch.Tensor:
        q, k, v = self.qkv(x).unflatten(-1, (3, self.heads, -1)).unbind(1)  # (N, H, dh) x3
        return self.proj(packed_attention(q, k, v, layout, cross=False).flatten(1))


class PackedCrossAttention(nn.Module):
    def __init__(self, d: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d, 2 * d)
        self.proj = nn.Linear(d, d)

    def keys_values(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Nk, d) condition tokens -> keys, values (Nk, H, dh); constant over sampling."""
        k, v = self.kv(cond).unflatten(-1, (2, self.heads, -1)).unbind(1)
        return k, v

    def forward(self, x: torch.Tensor, kv: tuple[torch.Tensor, torch.Tensor],
                layout: PackedLayout) -> torch.Tensor:
        q = self.q(x).unflatten(-1, (self.heads, -1))                       # (Nq, H, dh)
        return self.proj(packed_attention(q, *kv, layout, cross=True).flatten(1))


class DiTBlock(nn.Module):
    """Self-attention, cross-attention, MLP; each modulated by xi (adaLN-Zero)."""

    def __init__(self, d: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.attn = PackedSelfAttention(d, heads)
        self.norm2 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.cross = PackedCrossAttention(d, heads)
        self.norm3 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        hidden = int(d * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(d, hidden), nn.GELU(),
                                 nn.Linear(hidden, d))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 9 * d))

    def forward(self, x: torch.Tensor, mod: torch.Tensor,
                kv: tuple[torch.Tensor, torch.Tensor], layout: PackedLayout,
                self_layout: PackedLayout | None = None) -> torch.Tensor:
        """x (Nq, d) tokens; mod (B, 9d) = adaLN_modulation(xi), one row per stow.

        :param layout: the stows' layout (cross-attention, modulations).
        :param self_layout: the self-attention's, when the stows run several samples each
            (DiTContext); default ``layout``.
        """
        mod = torch.index_select(mod, 0, layout.q_seg)                   # (Nq, 9d)
        sh1, sc1, g1, sh2, sc2, g2, sh3, sc3, g3 = mod.chunk(9, dim=-1)   # (Nq, d) each
        x = torch.addcmul(x, g1, self.attn(modulate(self.norm1(x), sh1, sc1),
                                           self_layout or layout))
        x = torch.addcmul(x, g2, self.cross(modulate(self.norm2(x), sh2, sc2), kv, layout))
        return torch.addcmul(x, g3, self.mlp(modulate(self.norm3(x), sh3, sc3)))


class FinalLayer(nn.Module):
    """adaLN + linear back to patch latents."""

    def __init__(self, d: int, patch_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(d, patch_dim)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 2 * d))

    def forward(self, x: torch.Tensor, mod: torch.Tensor, layout: PackedLayout) -> torch.Tensor:
        """x (Nq, d); mod (B, 2d) = adaLN_modulation(xi)."""
        shift, scale = torch.index_select(mod, 0, layout.q_seg).chunk(2, dim=-1)  # (Nq, d)
        return self.linear(modulate(self.norm(x), shift, scale))          # (Nq, c p p)


@dataclass
class DiTContext:
    """Everything about a batch that does not change across diffusion steps.

    With ``repeats`` > 1 every stow is sampled that many times (its copies adjacent): the
    condition tokens, their keys and values and the intent embedding are computed once per
    stow; only the noisy tokens (and their self-attention) are per copy.
    """

    layout: PackedLayout                                  # per stow, copies joined
    slot_tokens: torch.Tensor                             # (sum S * repeats, T, d)
    psi_intent: torch.Tensor                              # (B, d): Psi_place + Psi_push
    kv: list[tuple[torch.Tensor, torch.Tensor]]           # per block: (Nk, H, dh) x2
    self_layout: PackedLayout | None = None               # per copy; None: layout
    repeats: int = 1


class ForestDiT(nn.Module):
    """f_theta(x_t, t | stow context) on packed slot latents: epsilon or v (config.prediction)."""

    def __init__(self, config: WorldConfig):
        super().__init__()
        self.config = config
        d = config.width
        self.tokenizer = StowTokenizer(config)
        self.t_embedder = TimestepEmbedder(d)
        self.intent_embedder = IntentEmbedder(d)
        self.blocks = nn.ModuleList(DiTBlock(d, config.heads, config.mlp_ratio)
                                    for _ in range(config.depth))
        self.final_layer = FinalLayer(d, config.patch_dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Xavier linears; adaLN-Zero: modulation and output layers start at zero."""
        def _basic(m):
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        self.apply(_basic)
        for mlp in (self.t_embedder.mlp, self.intent_embedder.place.mlp,
                    self.intent_embedder.push.mlp):
            nn.init.normal_(mlp[0].weight, std=0.02)
            nn.init.normal_(mlp[2].weight, std=0.02)
        for block in self.blocks:
            nn.init.zeros_(block.adaLN_modulation[-1].weight)
            nn.init.zeros_(block.adaLN_modulation[-1].bias)
        for layer in (self.final_layer.adaLN_modulation[-1], self.final_layer.linear):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def context(self, batch: StowBatch, mode: str = 'grouped', repeats: int = 1
                ) -> DiTContext:
        """Condition tokens, their keys/values in every block, and the intent embedding.

        :param repeats: samples per stow (sampling): the noisy tokens are then
            sum S * repeats slots, packed as StowBatch.repeat_index orders them.
        """
        spatial = self.tokenizer.spatial_tokens(batch)                    # (B, T, d) | None
        cond, kv_lens = self.tokenizer.condition_tokens(batch, spatial)   # (Nk, d)
        layout = self.tokenizer.layout(batch.n_slots, kv_lens, mode, repeats)
        kv = [block.cross.keys_values(cond) for block in self.blocks]
        slot_tokens = self.tokenizer.slot_tokens(batch, spatial)
        self_layout = None
        if repeats > 1:
            slot_tokens = slot_tokens[batch.repeat_index(repeats).to(slot_tokens.device)]
            self_layout = self.tokenizer.self_layout(batch.n_slots, mode, repeats)
        return DiTContext(layout, slot_tokens, self.intent_embedder(batch.intent), kv,
                          self_layout, repeats)

    def modulations(self, t: torch.Tensor, psi_intent: torch.Tensor) -> list[torch.Tensor]:
        """xi = Psi_t + Psi_place + Psi_push -> AdaLN parameters of every block and the final
        layer: [(..., 9d)] * depth + [(..., 2d)]. t (...,), psi_intent (..., d) broadcast.

        Depends on the timestep and the intent only, so a sampler computes it for all its
        steps at once.
        """
        xi = self.t_embedder(t.flatten()).view(*t.shape, -1) + psi_intent        # (..., d)
        return [b.adaLN_modulation(xi) for b in self.blocks] + [
            self.final_layer.adaLN_modulation(xi)]

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, ctx: DiTContext,
                mods: list[torch.Tensor] | None = None) -> torch.Tensor:
        """Predict epsilon or v (config.prediction).

        :param x_t: (sum S * ctx.repeats, c, h, w) noisy post-stow slot latents, packed.
        :param t: (B,) timesteps, one per stow (its copies share it).
        :param mods: modulations(t, ctx.psi_intent), when precomputed.
        :returns: (sum S, c, h, w).
        """
        if mods is None:
            mods = self.modulations(t, ctx.psi_intent)                     # [(B, 9d)..]
        x = self.tokenizer.noisy_tokens(x_t, ctx.slot_tokens)             # (Nq, d)
        for block, kv, mod in zip(self.blocks, ctx.kv, mods):
            x = block(x, mod, kv, ctx.layout, ctx.self_layout)
        out = self.final_layer(x, mods[-1], ctx.layout)                    # (Nq, c p p)
        cfg = self.config
        out = out.unflatten(0, (x_t.shape[0], cfg.tokens_per_slot))        # (sum S, T, cpp)
        return unpatchify(out, cfg.patch, cfg.latent_channels)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


