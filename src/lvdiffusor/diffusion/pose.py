"""Yaw in the model's state (orientation part 2): the two representations to compare on val.

A category's rotational symmetry (lvdiffusor.geometry.SYMMETRIES) gives its order k, the number
of yaws per turn that draw the same object: 1 for `none` (a mug, its handle), 2 for `pi` (a knife
reads the same turned end for end), 0 for `full` (a plate has no yaw to learn). Every function
here works on k yaw, the angle on which the symmetry is a full turn, so one network and one noise
serve every category:

- embedded: a yaw is the point (cos k yaw, sin k yaw) on the unit circle, diffused in the plane
  like a position; the angle of the sampled vector, whatever its length, is the yaw (the
  renormalisation at the end of sampling), and a `full` object's two coordinates are 0 and
  masked out of the loss;
- wrapped: k yaw itself, noised on the real line and read modulo 2 pi (wrapped noise on the
  circle).

Yaws come back in lvdiffusor.geometry.fold_yaw's range ([-pi, pi) for none, [-pi/2, pi/2) for pi,
0 for full), and angular_error is lvdiffusor.geometry.angular_distance's turn modulo the symmetry,
in torch, so the model's losses and metrics and the numpy geometry agree (tests/test_pose.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch

from lvdiffusor.geometry import SYMMETRIES

ORDERS: dict[str, int] = {"full": 0, "pi": 2, "none": 1}
assert set(ORDERS) == set(SYMMETRIES), "an order for every symmetry"

_TWO_PI = 2.0 * math.pi


def symmetry_orders(categories: Sequence[str], symmetry: Callable[[str], str]) -> torch.Tensor:
    """Returns the (C,) int64 order k of each category (`symmetry`: a domain's, category -> name)."""
    names = [symmetry(c) for c in categories]
    unknown = sorted({n for n in names if n not in ORDERS})
    if unknown:
        raise ValueError(f"unknown symmetry {unknown[0]!r}: expected one of {sorted(ORDERS)}")
    return torch.tensor([ORDERS[n] for n in names], dtype=torch.int64)


def wrap(angle: torch.Tensor) -> torch.Tensor:
    """Returns the angle in [-pi, pi)."""
    return torch.remainder(angle + math.pi, _TWO_PI) - math.pi


def embed_yaw(yaw: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Returns (..., 2): (cos k yaw, sin k yaw), and (0, 0) where k is 0 (a round object)."""
    k = k.to(yaw.dtype)
    ky = k * yaw
    on = (k > 0).to(yaw.dtype)
    return torch.stack([torch.cos(ky) * on, torch.sin(ky) * on], dim=-1)


def yaw_of_embedding(features: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Returns the yaw (...,) of sampled (..., 2) features: the angle of the vector over k, in
    fold_yaw's range; 0 where k is 0, and where the vector is exactly 0 (no angle to read)."""
    return yaw_of_wrapped(torch.atan2(features[..., 1], features[..., 0]), k)


def yaw_of_wrapped(k_yaw: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Returns the yaw (...,) of k yaw (any real number), in fold_yaw's range; 0 where k is 0."""
    kf = k.to(k_yaw.dtype)
    return torch.where(k > 0, wrap(k_yaw) / kf.clamp(min=1.0), torch.zeros_like(k_yaw))


def angular_error(a: torch.Tensor, b: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Returns the smallest turn between yaws a and b modulo the symmetry (radians, in
    [0, pi / k]); 0 where k is 0."""
    kf = k.to(a.dtype)
    turn = wrap(kf * (a - b)).abs()
    return torch.where(k > 0, turn / kf.clamp(min=1.0), torch.zeros_like(turn))
