"""The sampling denoiser (dicart.model.fast_denoise) against the network's own forward pass."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from dicart.checkpoint import NetConfig
from dicart.model.diffusion import DiscreteDiffusion
from dicart.model.fast_denoise import CachedDenoiser
from dicart.model.network import DICArtNet

pytestmark = pytest.mark.unit


def _trained_looking(config: NetConfig, steps: int = 20) -> DICArtNet:
    """A network with every weight drawn afresh, biases and norms included (a fresh network's
    zero biases and unit norms would hide a bias or a norm read from the wrong place)."""
    torch.manual_seed(3)
    net = DICArtNet(config, steps)
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0.0, 0.2)
    return net.eval()


@pytest.mark.parametrize("config", [NetConfig(n_parts=4, layers=2), NetConfig(n_parts=2, layers=3, heads=2, width=64)])
@pytest.mark.parametrize("batch", [1, 3])
def test_cached_denoiser_agrees_with_the_network_at_every_step(config: NetConfig, batch: int) -> None:
    net = _trained_looking(config)
    gen = torch.Generator().manual_seed(1)
    points = torch.randn(batch, 96, 3, generator=gen) * 0.1
    normals = torch.nn.functional.normalize(torch.randn(batch, 96, 3, generator=gen), dim=-1)
    with torch.no_grad():
        f, g = net.features(points, normals if config.normals else None)
        memory = net.memory(f)
        cached = CachedDenoiser(net, memory, g)
        for t in (20, 13, 1, 0):
            xt = torch.randint(0, config.bins + 1, (batch, net.n_tokens), generator=gen)
            steps = torch.tensor([t] * batch) if batch == 1 else torch.tensor([t, max(t - 1, 0), 20][:batch])
            want = net.denoise(xt, steps, memory, g)
            got = cached(xt, steps)
            assert got.shape == want.shape
            torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)
            assert (got - want).abs().max() < 1e-3 * want.abs().max()


def test_a_whole_reverse_process_decodes_the_same_tokens() -> None:
    net = _trained_looking(NetConfig(n_parts=2, layers=2))
    diffusion = DiscreteDiffusion(net.config.bins, net.steps, 0.1)
    with torch.no_grad():
        f, g = net.features(torch.randn(2, 64, 3) * 0.1, torch.nn.functional.normalize(torch.randn(2, 64, 3), dim=-1))
        memory = net.memory(f)
        a = diffusion.sample(
            lambda x, t: net.denoise(x, t, memory, g), 2, net.n_tokens, "flow", 10, torch.Generator().manual_seed(0)
        )
        b = diffusion.sample(
            CachedDenoiser(net, memory, g), 2, net.n_tokens, "flow", 10, torch.Generator().manual_seed(0)
        )
    torch.testing.assert_close(b[0], a[0], rtol=0, atol=0)
    torch.testing.assert_close(b[1], a[1], rtol=1e-4, atol=1e-5)


def test_layers_it_cannot_run_are_refused() -> None:
    net = _trained_looking(NetConfig(n_parts=2, layers=1))
    net.decoder.layers[0].norm_first = False
    f, g = net.features(torch.zeros(1, 8, 3), torch.zeros(1, 8, 3))
    with pytest.raises(ValueError, match="pre-norm"):
        CachedDenoiser(net, net.memory(f), g)
    net.decoder.layers[0].norm_first = True
    net.decoder.layers[0].activation = nn.functional.gelu
    with pytest.raises(ValueError, match="ReLU"):
        CachedDenoiser(net, net.memory(f), g)
