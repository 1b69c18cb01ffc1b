"""Yaw in the model's state (lvdiffusor.diffusion.pose) agrees with the numpy geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lvdiffusor.diffusion.pose import (
    ORDERS,
    angular_error,
    embed_yaw,
    symmetry_orders,
    wrap,
    yaw_of_embedding,
    yaw_of_wrapped,
)
from lvdiffusor.geometry import angular_distance, fold_yaw


def _yaws(n: int = 10_000, seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).uniform(-20.0, 20.0, n))


@pytest.mark.parametrize("symmetry", sorted(ORDERS))
def test_a_yaw_comes_back_folded_by_its_symmetry(symmetry):
    """Embedded and wrapped, a yaw reads back as fold_yaw reads it, to 1e-9 rad."""
    yaw = _yaws()
    k = torch.full(yaw.shape, ORDERS[symmetry])
    want = fold_yaw(yaw.numpy(), symmetry)
    for got in (yaw_of_embedding(embed_yaw(yaw, k), k), yaw_of_wrapped(k * yaw, k)):
        # the same yaw: fold_yaw's range is half-open, so compare as turns too
        assert np.max(angular_distance(got.numpy(), want, symmetry)) < 1e-9
        half = {"full": 0.0, "pi": math.pi / 2, "none": math.pi}[symmetry]
        assert torch.all(got >= -half) and torch.all(got <= half)


def test_the_embedding_is_the_same_for_yaws_that_draw_the_same_object():
    """A knife turned end for end embeds to the same point; a mug turned half way does not; a
    plate's embedding is zero at every yaw."""
    yaw = _yaws(1000, 1)
    ones = torch.ones_like(yaw, dtype=torch.int64)
    assert torch.allclose(embed_yaw(yaw, 2 * ones), embed_yaw(yaw + math.pi, 2 * ones), atol=1e-9)
    far = (embed_yaw(yaw, ones) - embed_yaw(yaw + math.pi, ones)).norm(dim=-1)
    assert torch.allclose(far, torch.full_like(far, 2.0), atol=1e-9)
    assert torch.all(embed_yaw(yaw, 0 * ones) == 0.0)
    unit = embed_yaw(yaw, ones).norm(dim=-1)
    assert torch.allclose(unit, torch.ones_like(unit), atol=1e-12)


def test_a_sampled_vector_of_any_length_reads_as_its_angle():
    """The renormalisation: the yaw of a vector does not depend on its length."""
    yaw = _yaws(1000, 2)
    k = torch.full(yaw.shape, 2)
    scale = torch.from_numpy(np.random.default_rng(3).uniform(0.01, 5.0, (1000, 1)))
    got = yaw_of_embedding(embed_yaw(yaw, k) * scale, k)
    assert np.max(angular_distance(got.numpy(), yaw.numpy(), "pi")) < 1e-9
    assert yaw_of_embedding(torch.zeros(3, 2, dtype=torch.float64), torch.full((3,), 2)).eq(0).all()


@pytest.mark.parametrize("symmetry", sorted(ORDERS))
def test_angular_error_is_the_geometrys_turn(symmetry):
    a, b = _yaws(5000, 4), _yaws(5000, 5)
    k = torch.full(a.shape, ORDERS[symmetry])
    want = angular_distance(a.numpy(), b.numpy(), symmetry)
    assert np.max(np.abs(angular_error(a, b, k).numpy() - want)) < 1e-9


def test_gradients_flow_through_the_error_and_the_embedding():
    yaw = torch.tensor([0.3, -2.0, 1.0], dtype=torch.float64, requires_grad=True)
    k = torch.tensor([1, 2, 0])
    (embed_yaw(yaw, k).sum() + angular_error(yaw, torch.zeros(3, dtype=torch.float64), k).sum()).backward()
    assert torch.isfinite(yaw.grad).all() and yaw.grad[2] == 0.0


def test_orders_come_from_the_domains_symmetries(domains):
    d = domains["dinner_vanilla"]
    k = symmetry_orders(d.categories, d.symmetry)
    assert k.tolist() == [ORDERS[d.symmetry(c)] for c in d.categories]
    assert k[d.categories.index("plate")] == 0 and k[d.categories.index("knife")] == 2
    assert k[d.categories.index("cup")] == 1
    with pytest.raises(ValueError, match="unknown symmetry 'twofold'"):
        symmetry_orders(["plate"], lambda c: "twofold")


def test_wrap_is_half_open():
    assert wrap(torch.tensor(math.pi, dtype=torch.float64)) == -math.pi
    assert wrap(torch.tensor(-math.pi, dtype=torch.float64)) == -math.pi
