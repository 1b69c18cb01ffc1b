"""The score network: a graph network over the objects of a scene (paper, Sec. IV-B, appendix).

Every scene is a fully connected graph (self-loops included); node i holds its position x_i
(and, with an orientation, its yaw coordinates: lvdiffusor.diffusion.pose), its size and a
category embedding. Two EdgeConv layers (Wang et al. 2019) aggregate the messages
relu(Theta [h_i, h_j - h_i]) over all j by max and by mean. A Gaussian-Fourier embedding of t is
concatenated into the features after the first EdgeConv, and the output is divided by sigma(t),
so the network predicts sigma(t) times the score (Song et al. 2021, the `marginal_prob_std` trick).

The network knows sigma(t) only through the callable it is given (VESDE.sigma) and nothing of
any solver.

One model for many functions (issue 32) reads the function as well (`function`, a
FunctionCondition of lvdiffusor.diffusion.function_conditioning): by FiLM, a scale and a shift of
the node features after the encoding and after every EdgeConv, or by tokens, one more node per
part of the function and one for the workspace's size, that the objects exchange messages with and
whose outputs are dropped. A network without one (a per-domain model) has none of those modules and
computes what it computed before they existed, to the bit.

Speed. Theta [h_i, h_j - h_i] = (Theta_a - Theta_b) h_i + Theta_b h_j, so each EdgeConv costs
per-node matmuls (O(N)) and an O(N^2) broadcast add + relu + sum, not an O(N^2) matmul.
`lin_ij` holds Theta_a - Theta_b and Theta_b stacked, so one matmul makes both: the same
function class as the textbook EdgeConv (with a redundant bias of d_out values). The max is
O(N) as well: relu is monotone, so max_j relu(a_i + b_j) = relu(a_i + max_j b_j). Padded
objects get a large negative bias on their b_j: they never win max_j b_j, and relu gives
exactly 0 for their messages, which adds nothing to the sum.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn
from torch.nn import functional as F

from lvdiffusor.diffusion.function_conditioning import FiLM, FunctionCondition, FunctionEmbedding, FunctionNodes
from lvdiffusor.diffusion.pose import reflect_score, reflect_state, state_dims, yaw_inputs

_EDGE_BLOCK = 1 << 19  # message elements per block: 2 MiB of fp32, inside L2
_MASKED = -1.0e9  # finite: -inf would give 0 * inf = nan in the backward of the masked messages


class GaussianFourierProjection(nn.Module):
    """Returns [sin(2 pi W t), cos(2 pi W t)] with fixed random W ~ N(0, scale^2) (Tancik et al.)."""

    def __init__(self, dim: int, scale: float):
        super().__init__()
        self.register_buffer("W", torch.randn(dim // 2) * scale)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        proj = t[:, None] * self.W[None, :] * (2.0 * math.pi)
        return torch.cat([torch.sin(proj), torch.cos(proj)], dim=-1)


class EdgeConv(nn.Module):
    """Returns node features Theta_post [max_j m_ij, mean_j m_ij], m_ij = relu(Theta [h_i, h_j - h_i] + Phi c).

    `c` is an optional per-scene context (the time embedding) concatenated to every node's input.
    """

    def __init__(self, d_in: int, d_out: int, d_ctx: int = 0):
        super().__init__()
        # One matmul gives both per-node products: rows [:d_out] are Theta_a - Theta_b (for h_i),
        # rows [d_out:] are Theta_b (for h_j). The second half of the bias is redundant with
        # the first (both add to every message); it is kept so that one addmm does it all.
        self.lin_ij = nn.Linear(d_in, 2 * d_out)
        # The context is the same for h_i and h_j of a scene, so its two weight blocks act as one.
        self.lin_ctx = nn.Linear(d_ctx, d_out, bias=False) if d_ctx else None
        self.post = nn.Linear(2 * d_out, d_out)

    def forward(self, h: torch.Tensor, masked: torch.Tensor, inv_count: torch.Tensor,
                ctx: torch.Tensor | None = None) -> torch.Tensor:
        a, b = self.lin_ij(h).chunk(2, dim=-1)
        if self.lin_ctx is not None and ctx is not None:
            a = a + self.lin_ctx(ctx)[:, None, :]
        b = b + masked  # (B, N, D); padded j get a large negative bias
        # relu is monotone, so max_j relu(a_i + b_j) = relu(a_i + max_j b_j): the max is O(N).
        top = torch.relu(a + b.amax(dim=1, keepdim=True))
        # post([top, mean]) without materialising the concatenation
        d = top.shape[-1]
        w = self.post.weight
        out = F.linear(top, w[:, :d], self.post.bias) + F.linear(_mean_messages(a, b) * inv_count, w[:, d:])
        return out.relu_()

    def matmul_flops(self, rows: int, scenes: int) -> int:
        """Returns the multiply-add FLOPs (x2) of this layer's matmuls for `rows` nodes."""
        d_in, d_out = self.lin_ij.in_features, self.lin_ij.out_features // 2
        ctx = self.lin_ctx.in_features if self.lin_ctx is not None else 0
        return 2 * rows * (2 * d_in * d_out + 2 * d_out * d_out) + 2 * scenes * ctx * d_out


def _mean_messages(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Returns sum_j relu(a_i + b_j), (B, N, D), in blocks of scenes that stay in cache."""
    per_scene = a.shape[1] * b.shape[1] * a.shape[2]
    block = max(1, _EDGE_BLOCK // max(per_scene, 1))
    if a.shape[0] <= block:
        return (a[:, :, None, :] + b[:, None, :, :]).relu_().sum(dim=2)
    return torch.cat([
        (a[k:k + block, :, None, :] + b[k:k + block, None, :, :]).relu_().sum(dim=2)
        for k in range(0, a.shape[0], block)
    ])


class ObjectAttention(nn.Module):
    """Returns h + MultiHeadAttention(LayerNorm(h)) over the objects of each scene (padding masked)."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)

    def forward(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = self.norm(h)
        out, _ = self.attn(x, x, x, key_padding_mask=~mask, need_weights=False)
        return h + out * mask[..., None].to(h.dtype)

    def matmul_flops(self, rows: int) -> int:
        d = self.norm.normalized_shape[0]
        return 2 * rows * 4 * d * d  # q, k, v and the output projection (the N x N scores are small)


class GraphScoreNet(nn.Module):
    """Returns the score s_theta(x, t | sizes, categories) of padded batches of scenes, (B, N, D).

    The sizes and the orientation are params.yaml's `model` block (conf/model/), keyword-only and
    required: the model file records them and lvdiffusor.diffusion.model.build_score_net passes
    every one. With an orientation, `orders` (C,) is each category's symmetry order (a buffer of
    the weights): the yaw coordinates of a round category (order 0) get a score of 0.
    With `function` (a joint model's), forward takes each scene's function tokens and workspace.
    """

    def __init__(self, num_categories: int, sigma: Callable[[torch.Tensor], torch.Tensor], *,
                 hidden: int, category_embedding: int, time_embedding: int,
                 fourier_scale: float, sigma_data: float, layers: int, attention_heads: int,
                 orientation: str, orders: torch.Tensor | None = None,
                 function: FunctionCondition | None = None):
        super().__init__()
        if layers < 2:
            raise ValueError(f"the score network needs at least 2 EdgeConv layers, got {layers}")
        self.sigma = sigma
        self.sigma_data = float(sigma_data)
        self.orientation = orientation
        self.dims = state_dims(orientation)
        if self.dims > 2:
            if orders is None or tuple(orders.shape) != (num_categories,):
                raise ValueError(f"orientation {orientation!r} needs the symmetry order of each of the "
                                 f"{num_categories} categories")
            self.register_buffer("orders", torch.as_tensor(orders, dtype=torch.int64).clone())
        self.embed = nn.Embedding(num_categories, category_embedding)
        self.encode = nn.Linear((4 if self.dims == 2 else 6) + category_embedding, hidden)
        self.fourier = GaussianFourierProjection(time_embedding, fourier_scale)
        self.time = nn.Linear(time_embedding, time_embedding)
        self.conv1 = EdgeConv(hidden, hidden)
        self.conv2 = EdgeConv(hidden, hidden, d_ctx=time_embedding)
        # Layers beyond the paper's two, and an optional self-attention over the objects (model.layers,
        # model.attention_heads: the capacity study, docs/diffusion.md).
        self.more = nn.ModuleList(EdgeConv(hidden, hidden, d_ctx=time_embedding) for _ in range(layers - 2))
        self.attention = ObjectAttention(hidden, attention_heads) if attention_heads else None
        self.head_h = nn.Linear(hidden, hidden)
        self.head_t = nn.Linear(time_embedding, hidden, bias=False)
        self.out = nn.Linear(hidden, self.dims)
        # Built last, so that a network without a function draws its initial weights as before.
        self.function = function
        if function is not None:
            self.function_embed = FunctionEmbedding(function.rows, function.dim)
            if function.kind == "film":
                self.film = FiLM(function.dim, [hidden] * (1 + layers))
            else:
                self.function_nodes = FunctionNodes(function.dim, hidden)

    def forward(self, x: torch.Tensor, t: torch.Tensor, sizes: torch.Tensor,
                categories: torch.Tensor, mask: torch.Tensor,
                function: tuple[torch.Tensor, ...] | None = None) -> torch.Tensor:
        """Returns the scores (B, N, D), zero at padded objects (and at a round object's yaw).

        x: (B, N, D) the state, normalised; sizes: (B, N, 2) normalised; t: (B,);
        categories: (B, N) long; mask: (B, N) bool; function: a joint model's (tokens (B, P) long,
        workspace (B, 2) in metres[, mirror (B,) bool]) of each scene, which a network with a
        FunctionCondition needs and one without refuses. A mirrored scene's state is read mirrored in
        x (lvdiffusor.diffusion.pose.reflect_state) and its score taken back: s(x) = M s_net(M x).
        """
        if (function is None) != (self.function is None):
            raise ValueError("this score network reads a function, and none was given" if function is None
                             else "this score network reads no function, and one was given")
        flip = None
        if function is not None and len(function) > 2 and function[2] is not None:
            order = self.orders[categories] if self.dims > 2 else torch.zeros_like(categories)
            flip = function[2][:, None, None]
            x = torch.where(flip, reflect_state(x, order, self.orientation), x)
        sigma = self.sigma(t)
        # Inputs of unit scale at every noise level (Karras et al. 2022, c_in); the data have
        # a spread of about sigma_data in normalised units.
        c_in = torch.rsqrt(sigma * sigma + self.sigma_data ** 2)[:, None, None]
        if self.dims == 2:
            feats = torch.cat([x * c_in, sizes, self.embed(categories)], dim=-1)
        else:
            turn = yaw_inputs(x[..., 2:], self.orientation, c_in)
            feats = torch.cat([x[..., :2] * c_in, turn, sizes, self.embed(categories)], dim=-1)
        h = self.encode(feats).relu_()
        objects, nodes, film = mask, h.shape[1], None
        if function is not None:
            parts = self.function_embed(function[0], function[1])
            if self.function.kind == "film":
                film = self.film(parts)
                h = FiLM.modulate(h, film[0])
            else:
                h, mask = self.function_nodes.join(h, mask, parts)
        maskf = mask.to(h.dtype)[..., None]
        masked = (1.0 - maskf) * _MASKED
        inv_count = 1.0 / maskf.sum(dim=1, keepdim=True).clamp(min=1.0)
        temb = torch.relu(self.time(self.fourier(t)))
        for layer, conv in enumerate((self.conv1, self.conv2, *self.more)):
            h = conv(h, masked, inv_count, ctx=temb if layer else None)
            if film is not None:
                h = FiLM.modulate(h, film[layer + 1])
        if self.attention is not None:
            h = self.attention(h, mask)
        if h.shape[1] != nodes:  # the function's nodes are dropped
            h, mask = FunctionNodes.split(h, nodes), objects
        maskf = objects.to(h.dtype)[..., None]
        h = (self.head_h(h) + self.head_t(temb)[:, None, :]).relu_()
        out = self.out(h) * maskf / sigma[:, None, None]
        if self.dims > 2:
            turns = (self.orders[categories] > 0).to(out.dtype)[..., None]
            out = torch.cat([out[..., :2], out[..., 2:] * turns], dim=-1)
        if flip is not None:
            out = torch.where(flip, reflect_score(out, order, self.orientation), out)
        return out

    def matmul_flops(self, rows: int, scenes: int) -> int:
        """Returns the FLOPs of one forward's matmuls for `rows` real nodes in `scenes` scenes."""
        hidden = self.encode.out_features
        temb = self.time.in_features
        return (
            2 * rows * self.encode.in_features * hidden
            + 2 * scenes * temb * temb
            + self.conv1.matmul_flops(rows, scenes)
            + self.conv2.matmul_flops(rows, scenes)
            + sum(conv.matmul_flops(rows, scenes) for conv in self.more)
            + (self.attention.matmul_flops(rows) if self.attention is not None else 0)
            + 2 * rows * hidden * hidden + 2 * scenes * temb * hidden
            + 2 * rows * hidden * self.dims
        )
