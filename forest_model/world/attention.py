# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Packed variable-length attention: one token sequence per mini-batch, attention per stow.

The tokens of all stows of a mini-batch are concatenated (no padding); attention (self and
cross) is confined to the tokens of one stow. Three equivalent implementations:

- ``mask``: one F.scaled_dot_product_attention call with a boolean block-diagonal mask;
- ``grouped``: consecutive stows with equal token counts are viewed as one (n, L) batch and
  attended in one call each (the collate sorts stows by slot count, so a mini-batch has at
  most max_slots groups, and all candidates of one prediction form a single group);
- ``loop``: one call per stow (reference).

``grouped`` is the default: on CPU the dense mask does O(N^2) work for the whole batch
(bench/bench_world.py measures it). A padded layout (every stow padded to the longest, with a
key-padding mask) exists only as the benchmark's baseline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F

__all__ = ['ATTENTION_MODES', 'PackedLayout', 'packed_attention']

ATTENTION_MODES = ('grouped', 'mask', 'loop')


@dataclass(frozen=True)
class _Group:
    q_start: int
    kv_start: int
    n: int
    q_len: int
    kv_len: int


@dataclass(frozen=True, eq=False)
class PackedLayout:
    """Token counts per stow of a packed mini-batch and the indexes derived from them."""

    q_lens: tuple[int, ...]
    kv_lens: tuple[int, ...]
    mode: str
    #: (Nq,) stow index of each noisy token.
    q_seg: torch.Tensor
    #: (Nk,) stow index of each condition token.
    kv_seg: torch.Tensor
    groups: tuple[_Group, ...]

    @property
    def n_stows(self) -> int:
        return len(self.q_lens)

    @classmethod
    def build(cls, q_lens: Sequence[int], kv_lens: Sequence[int], mode: str = 'grouped',
              device: torch.device | str | None = None) -> PackedLayout:
        """Layout of stows with q_lens noisy and kv_lens condition tokens, in this order."""
        if mode not in ATTENTION_MODES:
            raise ValueError(f'attention mode: expected one of {ATTENTION_MODES}, got {mode!r}')
        q_lens = tuple(int(n) for n in q_lens)
        kv_lens = tuple(int(n) for n in kv_lens)
        groups: list[_Group] = []
        qs = ks = 0
        for lq, lk in zip(q_lens, kv_lens):
            if mode != 'loop' and groups and (groups[-1].q_len, groups[-1].kv_len) == (lq, lk):
                g = groups[-1]
                groups[-1] = _Group(g.q_start, g.kv_start, g.n + 1, lq, lk)
            else:
                groups.append(_Group(qs, ks, 1, lq, lk))
            qs += lq
            ks += lk
        seg = torch.arange(len(q_lens), device=device)
        q_seg = torch.repeat_interleave(seg, torch.tensor(q_lens, device=device))
        kv_seg = torch.repeat_interleave(seg, torch.tensor(kv_lens, device=device))
        return cls(q_lens, kv_lens, mode, q_seg, kv_seg, tuple(groups))


def _sdpa_heads(q, k, v, mask=None):
    """(n, L, H, dh) tensors -> attention output (n, L, H, dh)."""
    out = F.scaled_dot_product_attention(q.transpose(1, 2), k.transpose(1, 2),
                                         v.transpose(1, 2), attn_mask=mask)
    return out.transpose(1, 2)


def packed_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor,
                     layout: PackedLayout, cross: bool) -> torch.Tensor:
    """Attention confined to each stow.

    :param q: (Nq, H, dh) queries of the noisy tokens.
    :param k: (Nk, H, dh) keys (noisy tokens for self-attention, condition tokens for cross).
    :param v: like k.
    :param cross: True when k/v are the condition tokens.
    :returns: (Nq, H, dh).
    """
    k_seg = layout.kv_seg if cross else layout.q_seg
    if layout.mode == 'mask':
        mask = layout.q_seg[:, None] == k_seg[None, :]                  # (Nq, Nk)
        return _sdpa_heads(q[None], k[None], v[None], mask[None, None])[0]
    outs = []
    for g in layout.groups:
        lk = g.kv_len if cross else g.q_len
        ks = g.kv_start if cross else g.q_start
        qg = q[g.q_start:g.q_start + g.n * g.q_len].unflatten(0, (g.n, g.q_len))
        kg = k[ks:ks + g.n * lk].unflatten(0, (g.n, lk))                # (n, Lk, H, dh)
        vg = v[ks:ks + g.n * lk].unflatten(0, (g.n, lk))
        outs.append(_sdpa_heads(qg, kg, vg).flatten(0, 1))
    return outs[0] if len(outs) == 1 else torch.cat(outs)
