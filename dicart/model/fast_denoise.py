"""The denoiser for sampling: :meth:`DICArtNet.denoise` with everything that does not change
between reverse steps computed once per observation.

A reverse process calls the denoiser at every step (100 by default) on the same point memory
and global feature. :class:`CachedDenoiser` projects the memory to every decoder layer's
cross-attention keys and values once (the largest matrix products of a step: 128 memory points
against 24 tokens) and every step's time-and-global-feature conditioning once, and runs the decoder layers as
plain tensor operations (no module dispatch). It reads the network's own weights, in inference
only (no dropout, no gradients); :meth:`DICArtNet.denoise` stays the training path, and the two
agree to float rounding (tested).
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from dicart.model.network import DICArtNet, timestep_embedding
from dicart.model.tokenizer import TOKENS_PER_PART


@dataclasses.dataclass(frozen=True)
class _Layer:
    """One pre-norm decoder layer's weights, with its cross-attention keys and values."""

    norms: tuple[nn.LayerNorm, nn.LayerNorm, nn.LayerNorm]
    self_in: tuple[torch.Tensor, torch.Tensor]  # (3W, W), (3W,)
    self_out: tuple[torch.Tensor, torch.Tensor]
    cross_q: tuple[torch.Tensor, torch.Tensor]  # (W, W), (W,)
    cross_out: tuple[torch.Tensor, torch.Tensor]
    ff: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]
    keys: torch.Tensor  # (B, heads, M, d)
    values: torch.Tensor


def _heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(B, L, W) -> (B, heads, L, W / heads)."""
    b, n, w = x.shape
    return x.view(b, n, heads, w // heads).transpose(1, 2)


def _merge(x: torch.Tensor) -> torch.Tensor:
    """(B, heads, L, d) -> (B, L, heads * d)."""
    b, h, n, d = x.shape
    return x.transpose(1, 2).reshape(b, n, h * d)


def cache_layers(decoder: nn.TransformerDecoder, memory: torch.Tensor, heads: int) -> list[_Layer]:
    """The weights of a pre-norm decoder's layers (ReLU feed-forward blocks) with the
    cross-attention keys and values of ``memory`` (B, M, W), projected once."""
    layers = []
    for layer in decoder.layers:
        if not layer.norm_first or layer.activation is not F.relu:
            raise ValueError("CachedDenoiser runs pre-norm decoder layers with ReLU feed-forward blocks")
        cross = layer.multihead_attn
        w = cross.embed_dim
        wq, wk, wv = cross.in_proj_weight.split(w)
        bq, bk, bv = cross.in_proj_bias.split(w)
        layers.append(
            _Layer(
                (layer.norm1, layer.norm2, layer.norm3),
                (layer.self_attn.in_proj_weight, layer.self_attn.in_proj_bias),
                (layer.self_attn.out_proj.weight, layer.self_attn.out_proj.bias),
                (wq, bq),
                (cross.out_proj.weight, cross.out_proj.bias),
                (layer.linear1.weight, layer.linear1.bias, layer.linear2.weight, layer.linear2.bias),
                _heads(F.linear(memory, wk, bk), heads),
                _heads(F.linear(memory, wv, bv), heads),
            )
        )
    return layers


def run_layers(layers: list[_Layer], h: torch.Tensor, heads: int) -> torch.Tensor:
    """The decoder's output for tokens ``h`` (B, L, W) (as ``decoder(h, memory)``, in inference)."""
    for layer in layers:
        n1, n2, n3 = layer.norms
        q, k, v = (_heads(x, heads) for x in F.linear(n1(h), *layer.self_in).chunk(3, dim=-1))
        h = h + F.linear(_merge(F.scaled_dot_product_attention(q, k, v)), *layer.self_out)
        q = _heads(F.linear(n2(h), *layer.cross_q), heads)
        keys, values = (m.expand(len(q), -1, -1, -1) for m in (layer.keys, layer.values))
        h = h + F.linear(_merge(F.scaled_dot_product_attention(q, keys, values)), *layer.cross_out)
        w1, b1, w2, b2 = layer.ff
        h = h + F.linear(F.relu(F.linear(n3(h), w1, b1)), w2, b2)
    return h


class CachedDenoiser:
    """``denoiser(xt, t)`` -> x0 logits (B, L, K), as ``net.denoise(xt, t, memory, g)``.

    Args:
        net: The network (its decoder layers must be pre-norm with ReLU feed-forward blocks,
            as :class:`DICArtNet` builds them).
        memory: (B, M, width) point memory (:meth:`DICArtNet.memory`).
        g: (B, 2C) global feature.
    """

    def __init__(self, net: DICArtNet, memory: torch.Tensor, g: torch.Tensor) -> None:
        c = net.config
        self.net, self.heads = net, c.heads
        self.bins_offset = c.bins + 1
        steps = torch.arange(net.steps + 1)  # every step's time embedding, once: (B, T + 1, W)
        self.cond = net.time_mlp(timestep_embedding(steps, c.width, net.steps))[None] + net.cond_proj(g)[:, None]
        self.layers = cache_layers(net.decoder, memory, c.heads)

    @torch.no_grad()
    def __call__(self, xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        net = self.net
        slot = torch.arange(xt.shape[1], device=xt.device) % TOKENS_PER_PART
        h = net.token_embed(slot * self.bins_offset + xt) + net.pos_embed[:, : xt.shape[1]]
        h = h + self.cond[torch.arange(len(t)), t][:, None]
        return net.out(run_layers(self.layers, h, self.heads))  # type: ignore[no-any-return]
