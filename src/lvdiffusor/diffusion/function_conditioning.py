"""The function as a condition of the score network (issue 32): the two ways the issue names.

One model for many functions reads, besides the scene's objects, the function the layout is for
(lvdiffusor.functions: a token per part, the scenario and the user's hand) and the workspace's
size (different tables, different desks). Both ways start from the same embedding of those
(FunctionEmbedding: one learned row per part's value, and the workspace's width and height in
metres through a linear map, each a vector of `dim`):

- FiLM (Perez et al. 2018): the sum of those vectors gives each layer a scale and a shift of its
  node features, h -> h (1 + gamma) + beta. The last linear map starts at zero, so that a new
  model begins as the unconditioned network and learns how much the function matters.
- Tokens: each vector becomes one more node of the graph (FunctionNodes), with no position, that
  every object exchanges messages with, as StructDiffusion reads its language tokens. The objects'
  outputs are read back; the function nodes' are dropped.

A further part of a function is more rows of the embedding in either way, not a new architecture.
Which way the joint model takes is chosen on val (docs/diffusion.md); this module is what both
share, tested on its own (tests/test_function_conditioning.py) before the network reads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import torch
from torch import nn

# The ways a score network reads the function (FunctionCondition.kind).
Conditioning = Literal["film", "tokens"]
CONDITIONINGS: tuple[str, ...] = get_args(Conditioning)


@dataclass(frozen=True)
class FunctionCondition:
    """How a joint model's network reads the function: `kind` (film or tokens), `rows` (the size of
    the token table, lvdiffusor.functions.FunctionTokens.size) and `dim` (the embedding's width).
    A per-domain model has none (GraphScoreNet's `function` None)."""

    kind: str
    rows: int
    dim: int

    def __post_init__(self) -> None:
        if self.kind not in CONDITIONINGS:
            raise ValueError(f"function conditioning {self.kind!r} is not one of {', '.join(CONDITIONINGS)}")
        if self.rows < 1 or self.dim < 1:
            raise ValueError(f"a function condition needs rows and a width, got {self.rows} rows of {self.dim}")


class FunctionEmbedding(nn.Module):
    """Returns (B, P + 1, dim): one vector per function part (a row of `rows`, the token table of
    lvdiffusor.functions.FunctionTokens) and one of the workspace's size (metres)."""

    def __init__(self, rows: int, dim: int):
        super().__init__()
        if rows < 1 or dim < 1:
            raise ValueError(f"a function embedding needs rows and a width, got {rows} rows of {dim}")
        self.parts = nn.Embedding(rows, dim)
        self.workspace = nn.Linear(2, dim)

    def forward(self, tokens: torch.Tensor, workspace: torch.Tensor) -> torch.Tensor:
        """tokens (B, P) long rows; workspace (B, 2) width and height in metres."""
        if tokens.dim() != 2 or workspace.shape != (tokens.shape[0], 2):
            raise ValueError(f"expected tokens (B, P) and workspace (B, 2), got {tuple(tokens.shape)} and "
                             f"{tuple(workspace.shape)}")
        return torch.cat([self.parts(tokens), self.workspace(workspace.to(self.workspace.weight.dtype))[:, None]], dim=1)


class FiLM(nn.Module):
    """A scale and a shift per layer of `widths`, from the function's summed embedding (B, dim)."""

    def __init__(self, dim: int, widths: Sequence[int]):
        super().__init__()
        self.widths = [int(w) for w in widths]
        self.hidden = nn.Linear(dim, dim)
        self.out = nn.Linear(dim, 2 * sum(self.widths))
        nn.init.zeros_(self.out.weight)  # gamma = beta = 0 at the start: the unconditioned network
        nn.init.zeros_(self.out.bias)

    def forward(self, parts: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Returns per layer (gamma, beta), each (B, width), of FunctionEmbedding's (B, P + 1, dim)."""
        film = self.out(torch.relu(self.hidden(parts.sum(dim=1))))
        out, start = [], 0
        for w in self.widths:
            gamma, beta = film[:, start:start + 2 * w].chunk(2, dim=-1)
            out.append((gamma, beta))
            start += 2 * w
        return out

    @staticmethod
    def modulate(h: torch.Tensor, gamma_beta: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        """Returns node features h (B, N, width) scaled and shifted per scene."""
        gamma, beta = gamma_beta
        return h * (1.0 + gamma[:, None, :]) + beta[:, None, :]


class FunctionNodes(nn.Module):
    """The function's vectors as extra nodes of the graph, of the network's hidden width."""

    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.project = nn.Linear(dim, hidden)

    def join(self, h: torch.Tensor, mask: torch.Tensor, parts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns the object nodes h (B, N, hidden) followed by the function's (B, P + 1, hidden),
        and the mask (B, N + P + 1) that holds them all (the function nodes are always there)."""
        nodes = torch.relu(self.project(parts))
        full = torch.ones(mask.shape[0], nodes.shape[1], dtype=mask.dtype, device=mask.device)
        return torch.cat([h, nodes], dim=1), torch.cat([mask, full], dim=1)

    @staticmethod
    def split(h: torch.Tensor, objects: int) -> torch.Tensor:
        """Returns the object nodes of joined features (B, N + P + 1, hidden): the first `objects`."""
        return h[:, :objects]
