"""The function as a condition of the score network (issue 32): FiLM and function nodes, on their own."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from lvdiffusor.diffusion.function_conditioning import FiLM, FunctionEmbedding, FunctionNodes
from lvdiffusor.diffusion.score_net import _MASKED, EdgeConv
from lvdiffusor.functions import Function, FunctionTokens

HIDDEN, DIM = 16, 8


def _tokens(domains, names):
    table = FunctionTokens()
    rows = torch.tensor([table.of(Function.of_domain(domains[n])) for n in names])
    ws = torch.tensor([[domains[n].workspace.width, domains[n].workspace.height] for n in names])
    return table, rows, ws


def test_the_embedding_is_a_vector_per_part_and_one_for_the_workspace(domains):
    table, rows, ws = _tokens(domains, ["office_lefthanded", "office_vanilla", "dinner_lefthanded"])
    emb = FunctionEmbedding(table.size, DIM)
    parts = emb(rows, ws)
    assert parts.shape == (3, rows.shape[1] + 1, DIM)
    # the two desks share the scenario's vector and differ in the hand's; the left hands agree
    assert torch.equal(parts[0, 0], parts[1, 0]) and not torch.equal(parts[0, 1], parts[1, 1])
    assert torch.equal(parts[0, 1], parts[2, 1]) and not torch.equal(parts[0, 2], parts[2, 2])  # other workspace
    with pytest.raises(ValueError, match="expected tokens"):
        emb(rows, ws[:, :1])


def test_film_starts_as_the_unconditioned_network(domains):
    table, rows, ws = _tokens(domains, ["office_lefthanded", "dinner_vanilla"])
    film = FiLM(DIM, [HIDDEN, 4])
    layers = film(FunctionEmbedding(table.size, DIM)(rows, ws))
    assert [tuple(g.shape) for g, _ in layers] == [(2, HIDDEN), (2, 4)]
    h = torch.randn(2, 5, HIDDEN)
    assert torch.equal(FiLM.modulate(h, layers[0]), h)


def test_function_nodes_join_the_objects_and_leave_them_as_they_were(domains):
    table, rows, ws = _tokens(domains, ["office_lefthanded", "dinner_vanilla"])
    nodes = FunctionNodes(DIM, HIDDEN)
    h = torch.randn(2, 5, HIDDEN)
    mask = torch.tensor([[True] * 5, [True] * 3 + [False] * 2])
    joined, full = nodes.join(h, mask, FunctionEmbedding(table.size, DIM)(rows, ws))
    assert joined.shape == (2, 5 + rows.shape[1] + 1, HIDDEN) and full.shape == joined.shape[:2]
    assert full[:, 5:].all() and torch.equal(full[:, :5], mask)
    assert torch.equal(FunctionNodes.split(joined, 5), h)


class _Toy(nn.Module):
    """One EdgeConv over the same objects, told the function by `way` (None: not told)."""

    def __init__(self, rows: int, way: str | None):
        super().__init__()
        self.way = way
        self.encode = nn.Linear(2, HIDDEN)
        self.emb = FunctionEmbedding(rows, DIM)
        self.film = FiLM(DIM, [HIDDEN])
        self.nodes = FunctionNodes(DIM, HIDDEN)
        self.conv = EdgeConv(HIDDEN, HIDDEN)
        self.out = nn.Linear(HIDDEN, 1)

    def forward(self, x, mask, rows, ws):
        h = torch.relu(self.encode(x))
        parts = self.emb(rows, ws)
        n = x.shape[1]
        if self.way == "film":
            h = FiLM.modulate(h, self.film(parts)[0])
        elif self.way == "tokens":
            h, mask = self.nodes.join(h, mask, parts)
        maskf = mask.to(h.dtype)[..., None]
        h = self.conv(h, (1.0 - maskf) * _MASKED, 1.0 / maskf.sum(dim=1, keepdim=True))
        return self.out(FunctionNodes.split(h, n))[..., 0]


@pytest.mark.parametrize("way", ["film", "tokens"])
def test_either_way_a_network_tells_two_functions_apart_on_the_same_objects(domains, way):
    """The same three objects must go +1 for the left-handed desk and -1 for the right-handed one:
    told the function either way, a small network learns it; not told, it cannot do better than 0."""
    torch.manual_seed(0)
    table, rows, ws = _tokens(domains, ["office_lefthanded", "office_vanilla"])
    x = torch.randn(1, 3, 2).expand(2, 3, 2)
    mask = torch.ones(2, 3, dtype=torch.bool)
    target = torch.tensor([[1.0] * 3, [-1.0] * 3])
    losses = {}
    for told in (way, None):
        net = _Toy(table.size, told)
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        for _ in range(150):
            loss = ((net(x, mask, rows, ws) - target) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        losses[told] = loss.item()
    assert losses[way] < 0.01
    assert losses[None] > 0.99  # the best without the function: 0 for both, a squared error of 1
