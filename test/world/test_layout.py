# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Channels-last convolutions (VAE, placement U-Net): the same numbers as contiguous NCHW,
kept through a checkpoint round trip, and contiguous outputs for everything downstream."""

import copy

import torch

from forest_model.world.config import VAEConfig
from forest_model.world.placement import FEATURES, PlacementConfig, PlacementNet
from forest_model.world.vae import MaskVAE, layout_of

CL = torch.channels_last


def _nchw(module: torch.nn.Module) -> torch.nn.Module:
    return copy.deepcopy(module).to(memory_format=torch.contiguous_format)


def test_vae_in_channels_last_computes_what_nchw_computes():
    torch.manual_seed(0)
    vae = MaskVAE(VAEConfig()).eval()
    assert layout_of(vae.decoder[0]) == CL and layout_of(vae.encoder[2]) == CL
    plain = _nchw(vae)
    assert layout_of(plain.decoder[0]) == torch.contiguous_format
    masks = torch.rand(6, 64, 64) > 0.6
    with torch.no_grad():
        z, z_plain = vae.encode(masks), plain.encode(masks)
        logits, logits_plain = vae.decode(z), plain.decode(z)
    assert z.is_contiguous() and logits.is_contiguous() and logits.shape == (6, 64, 64)
    # Different convolution kernels (blocked vs plain): equal to rounding, not bit for bit.
    assert torch.allclose(z, z_plain, atol=1e-4)
    assert torch.allclose(logits, logits_plain, atol=1e-3)


def test_placement_net_in_channels_last_computes_what_nchw_computes():
    torch.manual_seed(1)
    net = PlacementNet(PlacementConfig(64)).eval()
    planes = torch.rand(3, len(FEATURES), 64, 64)
    with torch.no_grad():
        out, out_plain = net(planes), _nchw(net)(planes)
    assert out.is_contiguous() and out.shape == (3, 64, 64)
    assert torch.allclose(out, out_plain, atol=1e-4)


def test_a_loaded_state_keeps_the_fast_layout_and_gradients_flow():
    torch.manual_seed(2)
    saved = _nchw(MaskVAE(VAEConfig())).state_dict()      # e.g. a checkpoint written NCHW
    vae = MaskVAE(VAEConfig())
    vae.load_state_dict(saved)
    assert layout_of(vae.decoder[0]) == CL
    assert torch.equal(vae.decoder[0].weight, saved['decoder.0.weight'])  # exact: a copy
    logits, mean, _ = vae(torch.rand(4, 64, 64) > 0.5)
    (logits.square().mean() + mean.square().mean()).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all()
               for p in vae.parameters() if p.requires_grad)
