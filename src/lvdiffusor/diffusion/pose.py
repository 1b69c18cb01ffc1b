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


def symmetries_of(domain) -> dict[str, str]:
    """Returns each category of a domain (lvdiffusor.domains.Domain) with its symmetry: what a goal
    model records (its `symmetries`)."""
    return {c: domain.symmetry(c) for c in domain.categories}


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


# The model's orientation (params.yaml model.orientation): the yaw coordinates of each object's
# state after its two of position. none: positions only (the paper's model); embedded:
# (cos k yaw, sin k yaw); wrapped: k yaw / pi on the real line, read modulo 2 (one turn).
ORIENTATIONS: dict[str, int] = {"none": 0, "embedded": 2, "wrapped": 1}


def state_dims(orientation: str) -> int:
    """Returns the coordinates of one object's state: 2 of position and the orientation's own."""
    try:
        return 2 + ORIENTATIONS[orientation]
    except KeyError:
        raise ValueError(f"orientation {orientation!r}: expected one of {', '.join(ORIENTATIONS)}") from None


def yaw_state(yaw: torch.Tensor, k: torch.Tensor, orientation: str) -> torch.Tensor:
    """Returns the (..., d) yaw coordinates of the state of objects of yaw `yaw` and order `k`
    (0 where k is 0: a round object has no yaw to learn); (..., 0) for orientation none."""
    if orientation == "embedded":
        return embed_yaw(yaw, k)
    if orientation == "wrapped":
        on = (k > 0).to(yaw.dtype)
        return (wrap(k.to(yaw.dtype) * yaw) / math.pi * on)[..., None]
    state_dims(orientation)
    return yaw.new_zeros((*yaw.shape, 0))


def yaw_of_state(features: torch.Tensor, k: torch.Tensor, orientation: str) -> torch.Tensor:
    """Returns the yaw (...,) in fold_yaw's range of sampled (..., d) yaw coordinates (yaw_state's
    inverse, and the renormalisation of embedded ones: the angle of the vector, whatever its length)."""
    if orientation == "embedded":
        return yaw_of_embedding(features, k)
    if orientation == "wrapped":
        return yaw_of_wrapped(features[..., 0] * math.pi, k)
    raise ValueError(f"orientation {orientation!r} has no yaw to read")


def yaw_inputs(features: torch.Tensor, orientation: str, c_in: torch.Tensor) -> torch.Tensor:
    """Returns the network's (..., 2) inputs of noisy yaw coordinates: embedded ones scaled by the
    positions' c_in (they are points of the plane, noised like positions); wrapped ones as the
    point (cos, sin) of their angle, so that a turn reads the same either side of the wrap."""
    if orientation == "embedded":
        return features * c_in
    if orientation == "wrapped":
        angle = features[..., 0] * math.pi
        return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)
    raise ValueError(f"orientation {orientation!r} has no yaw to read")


def reflection_signs(k: torch.Tensor, orientation: str, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Returns the (..., D) signs of the mirror in x (x -> -x, a yaw -> pi - yaw) on each coordinate
    of the state of objects of order `k`: (-1, 1) on the position, then on embedded yaw coordinates
    ((-1)^k, -(-1)^k), since (cos, sin) of k (pi - yaw) is ((-1)^k cos k yaw, -(-1)^k sin k yaw),
    and on a wrapped one -1 (reflect_state adds its offset)."""
    pos = torch.tensor([-1.0, 1.0], dtype=dtype, device=k.device).expand(*k.shape, 2)
    if orientation == "none":
        return pos
    parity = 1.0 - 2.0 * torch.remainder(k, 2).to(dtype)
    if orientation == "embedded":
        return torch.cat([pos, torch.stack([parity, -parity], dim=-1)], dim=-1)
    if orientation == "wrapped":
        return torch.cat([pos, -torch.ones(*k.shape, 1, dtype=dtype, device=k.device)], dim=-1)
    raise ValueError(f"orientation {orientation!r}: expected one of {', '.join(ORIENTATIONS)}")


def reflect_state(x: torch.Tensor, k: torch.Tensor, orientation: str) -> torch.Tensor:
    """Returns the (..., D) state mirrored in x: the positions' x negated and each yaw taken to
    pi - yaw, in the orientation's coordinates (a wrapped k yaw / pi to k - k yaw / pi, read
    modulo 2 as the network reads it). A mirror is its own inverse."""
    out = x * reflection_signs(k, orientation, x.dtype)
    if orientation == "wrapped":
        out = torch.cat([out[..., :2], out[..., 2:] + k.to(x.dtype)[..., None]], dim=-1)
    return out


def reflect_score(score: torch.Tensor, k: torch.Tensor, orientation: str) -> torch.Tensor:
    """Returns the score of the mirrored state taken back to the scene's frame: the mirror's
    linear part (reflection_signs) applied to it, as for any isometry."""
    return score * reflection_signs(k, orientation, score.dtype)
