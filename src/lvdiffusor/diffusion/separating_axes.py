"""Penetration of oriented boxes by separating axes, in torch: the push that guidance will make on
turned boxes (orientation part 2).

Two boxes overlap exactly when their projections overlap on each of the four axes of their edges
(the separating-axis theorem, as lvdiffusor.geometry.overlaps tests it in numpy). On axis a the
penetration is

    pen_a = r_i(a) + r_j(a) + clearance - |(p_i - p_j) . a|,   r_k(a) = w_k/2 |u_k . a| + h_k/2 |v_k . a|,

with u_k the box's width axis (cos yaw_k, sin yaw_k) and v_k its height axis. The pair's depth is
the least penetration over the four axes when all four are positive (0 otherwise), and the axis
of least penetration, pointed from j to i, is the way to part them: each box moving half the
depth along it, apart, separates an isolated pair exactly on that axis. At yaw 0 the four axes
are x, y, x, y, and the depth and the push are CollisionGuidance's axis-aligned ones, to rounding
(tests/test_separating_axes.py), with the tie at equal penetrations going to x as there.

The workspace term is the same on turned boxes: a box must keep its footprint (the axis-aligned
box around it as turned, lvdiffusor.geometry.aabb_half_extents) inside the workspace, and
inside_push brings back the centre of one that reaches past an edge.

Positions and sizes are in metres, as inside the guidance's penalty.
"""

from __future__ import annotations

import torch


def penetration(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, clearance: float = 0.0
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Returns the (B, N, N) depth of each pair (i, j) of boxes (0 where apart on some axis, and
    on the diagonal) and the (B, N, N, 2) unit axis of least penetration, pointed from j to i
    (ties of coincident centres broken by index, i > j pointing up the axis).

    p (B, N, 2) centres, yaw (B, N), sizes (B, N, 2) width and height, all in metres.

    Every reach comes from the pair's relative turn: on i's width axis, i reaches w_i / 2 and j
    reaches w_j / 2 |cos(yaw_j - yaw_i)| + h_j / 2 |sin(yaw_j - yaw_i)|, and so on for the other
    three axes, so the work is a few (B, N, N) products, not a projection of every corner.
    """
    n = p.shape[1]
    c, s = torch.cos(yaw), torch.sin(yaw)
    ci, si, cj, sj = c[:, :, None], s[:, :, None], c[:, None, :], s[:, None, :]
    cos_d = (ci * cj + si * sj).abs()  # |cos(yaw_j - yaw_i)|
    sin_d = (si * cj - ci * sj).abs()
    hw, hh = sizes[..., 0] / 2.0, sizes[..., 1] / 2.0
    wi, hi, wj, hj = hw[:, :, None], hh[:, :, None], hw[:, None, :], hh[:, None, :]
    dx = p[:, :, None, 0] - p[:, None, :, 0]  # from j to i
    dy = p[:, :, None, 1] - p[:, None, :, 1]
    along = torch.stack([dx * ci + dy * si, dy * ci - dx * si, dx * cj + dy * sj, dy * cj - dx * sj], dim=-1)
    pen = torch.stack([
        wi + (wj * cos_d + hj * sin_d),  # i's width axis
        hi + (wj * sin_d + hj * cos_d),  # i's height axis
        wj + (wi * cos_d + hi * sin_d),  # j's width axis
        hj + (wi * sin_d + hi * cos_d),  # j's height axis
    ], dim=-1) + clearance - along.abs()
    least, k = pen.min(dim=-1)  # the first least on a tie: x before y at yaw 0
    eye = torch.eye(n, dtype=torch.bool, device=p.device)
    depth = torch.where((least > 0) & ~eye, least, torch.zeros_like(least))
    one = torch.ones_like(dx)
    ax = torch.stack([ci * one, -si * one, cj * one, -sj * one], dim=-1)
    ay = torch.stack([si * one, ci * one, sj * one, cj * one], dim=-1)
    pick = k[..., None]
    axis = torch.stack([ax.gather(-1, pick).squeeze(-1), ay.gather(-1, pick).squeeze(-1)], dim=-1)
    side = along.gather(-1, pick).squeeze(-1)
    idx = torch.arange(n, device=p.device)
    tie = torch.where(idx[:, None] > idx[None, :], 1.0, -1.0).to(p.dtype)
    sign = torch.where(side > 0, 1.0, torch.where(side < 0, -1.0, tie))
    return depth, axis * sign[..., None]


def pair_push(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, pair_ok: torch.Tensor,
              clearance: float = 0.0) -> torch.Tensor:
    """Returns the (B, N, 2) push that parts the overlapping pairs that may not overlap (`pair_ok`
    (B, N, N)): each box of a pair moves half the pair's depth along its axis of least
    penetration, away from the other, summed over its pairs (metres)."""
    depth, axis = penetration(p, yaw, sizes, clearance)
    depth = depth * pair_ok
    return (depth[..., None] * axis / 2.0).sum(dim=2)


def footprint_half(sizes: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Returns the (..., 2) half extents of the axis-aligned box around each turned box: sizes / 2
    exactly at yaw 0 and at a half turn (a rectangle is the same one turned end for end)."""
    folded = torch.remainder(2.0 * yaw + torch.pi, 2.0 * torch.pi) / 2.0 - torch.pi / 2.0
    c, s = torch.cos(folded).abs(), torch.sin(folded).abs()
    w, h = sizes[..., 0], sizes[..., 1]
    return torch.stack([c * w + s * h, s * w + c * h], dim=-1) / 2.0


def inside_push(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, half_extent: torch.Tensor,
                inset: float = 0.0) -> torch.Tensor:
    """Returns the (B, N, 2) push that brings each box's footprint inside the workspace of
    `half_extent` (2,) less `inset`, per axis (0 for a box inside), in metres."""
    reach = half_extent - footprint_half(sizes, yaw) - inset
    return torch.relu(-reach - p) - torch.relu(p - reach)
