"""Penetration of oriented boxes by separating axes (lvdiffusor.diffusion.separating_axes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.guidance import CollisionGuidance
from lvdiffusor.diffusion.sampler_config import GuidanceConfig
from lvdiffusor.diffusion.separating_axes import (DensePairs, PairConstants, footprint_half, inside_push, pair_push,
                                                  penetration)
from lvdiffusor.geometry import aabb_half_extents, inside, overlaps


def _boxes(b: int, n: int, seed: int, turned: bool = True):
    rng = np.random.default_rng(seed)
    p = torch.from_numpy(rng.uniform(-0.25, 0.25, (b, n, 2)))
    sizes = torch.from_numpy(rng.uniform(0.02, 0.25, (b, n, 2)))
    yaw = torch.from_numpy(rng.uniform(-math.pi, math.pi, (b, n)) if turned else np.zeros((b, n)))
    return p, yaw, sizes


def test_at_yaw_zero_it_is_the_axis_aligned_guidance_push():
    """Depth and push at yaw 0 are CollisionGuidance's (its workspace term left out), ties to x."""
    b, n = 64, 7
    p, yaw, sizes = _boxes(b, n, 0, turned=False)
    half = (0.6, 0.4)
    h = torch.tensor(half, dtype=torch.float64)
    mask = torch.ones(b, n, dtype=torch.bool)
    mask[::3, -2:] = False
    batch = PaddedScenes(p / h, sizes / h, torch.zeros(b, n, dtype=torch.int64), mask, mask.sum(1).numpy(),
                         torch.ones(b, n, dtype=torch.int64))
    cfg = GuidanceConfig(weight=1.0, sigma_start=1.0, sigma_full=0.1, iterations=1, tolerance=0.0, clearance=0.005, inset=0.0,
                         support=False)
    guide = CollisionGuidance(cfg, batch, half, torch.zeros(1, 1, dtype=torch.bool))
    far = torch.full_like(guide.reach, 1e9)
    want = guide._push(p, guide.touch, guide.pair_ok, far, guide.mask)
    got = pair_push(p, yaw, sizes, guide.pair_ok, cfg.clearance) * guide.mask
    assert bool((want != 0).any())
    assert torch.allclose(got, want, atol=1e-12, rtol=0)


def test_a_pair_has_depth_exactly_when_the_geometry_says_it_overlaps():
    p, yaw, sizes = _boxes(2000, 2, 1)
    depth, axis = penetration(p, yaw, sizes, 0.0)
    hit = overlaps(p[:, 0].numpy(), sizes[:, 0].numpy(), yaw[:, 0].numpy(),
                   p[:, 1].numpy(), sizes[:, 1].numpy(), yaw[:, 1].numpy())
    assert 200 < hit.sum() < 1800
    assert np.array_equal(depth[:, 0, 1].numpy() > 0, hit)
    assert torch.equal(depth[:, 0, 1], depth[:, 1, 0]) and bool((depth[:, 0, 0] == 0).all())
    assert torch.allclose(axis[:, 0, 1], -axis[:, 1, 0])
    assert torch.allclose(axis.norm(dim=-1), torch.ones(2000, 2, 2, dtype=torch.float64))


def test_half_the_depth_each_way_parts_an_isolated_pair():
    """Each box moved by its push, the pair no longer overlaps (it touches on the parting axis)."""
    p, yaw, sizes = _boxes(2000, 2, 2)
    ok = torch.ones(2000, 2, 2, dtype=torch.bool)
    depth, _ = penetration(p, yaw, sizes, 0.0)
    moved = p + pair_push(p, yaw, sizes, ok, 0.0)
    after, _ = penetration(moved, yaw, sizes, 0.0)
    hit = depth[:, 0, 1] > 0
    assert int(hit.sum()) > 200
    assert float(after[hit, 0, 1].max()) < 1e-12


def test_pairs_that_may_overlap_are_not_pushed():
    p, yaw, sizes = _boxes(100, 5, 3)
    push = pair_push(p, yaw, sizes, torch.zeros(100, 5, 5, dtype=torch.bool), 0.0)
    assert torch.equal(push, torch.zeros(100, 5, 2, dtype=torch.float64))


def test_gradients_reach_the_yaw():
    """The depth is a function of the yaws with a gradient (guidance will turn boxes apart)."""
    p = torch.tensor([[[0.0, 0.0], [0.08, 0.0]]], dtype=torch.float64)
    yaw = torch.tensor([[0.3, -0.2]], dtype=torch.float64, requires_grad=True)
    sizes = torch.tensor([[[0.2, 0.05], [0.2, 0.05]]], dtype=torch.float64)
    depth, _ = penetration(p, yaw, sizes, 0.0)
    assert float(depth.detach()[0, 0, 1]) > 0
    depth.sum().backward()
    assert torch.isfinite(yaw.grad).all() and bool((yaw.grad != 0).any())


def test_the_footprint_is_the_geometrys():
    p, yaw, sizes = _boxes(50, 4, 4)
    yaw[:, 0] = 0.0
    yaw[:, 1] = math.pi
    want = aabb_half_extents(sizes.reshape(-1, 2).numpy(), yaw.reshape(-1).numpy()).reshape(50, 4, 2)
    got = footprint_half(sizes, yaw)
    assert np.allclose(got.numpy(), want, atol=1e-12, rtol=0)
    assert torch.equal(got[:, :2], sizes[:, :2] / 2.0)  # exactly, upright and a half turn away


def test_the_workspace_push_brings_a_turned_box_inside():
    """At yaw 0 it is CollisionGuidance's workspace term; at any yaw the pushed box lies inside."""
    b, n = 64, 5
    rng = np.random.default_rng(6)
    half = torch.tensor([0.6, 0.4], dtype=torch.float64)
    p = torch.from_numpy(rng.uniform(-0.8, 0.8, (b, n, 2)))
    sizes = torch.from_numpy(rng.uniform(0.02, 0.25, (b, n, 2)))
    upright = torch.zeros(b, n, dtype=torch.float64)
    mask = torch.ones(b, n, dtype=torch.bool)
    batch = PaddedScenes(p / half, sizes / half, torch.zeros(b, n, dtype=torch.int64), mask, mask.sum(1).numpy(),
                         torch.ones(b, n, dtype=torch.int64))
    cfg = GuidanceConfig(weight=1.0, sigma_start=1.0, sigma_full=0.1, iterations=1, tolerance=0.0, clearance=0.0, inset=0.01,
                         support=False)
    guide = CollisionGuidance(cfg, batch, tuple(half.tolist()), torch.zeros(1, 1, dtype=torch.bool))
    apart = torch.zeros_like(guide.pair_ok)
    want = guide._push(p, guide.touch, apart, guide.reach, guide.mask)
    assert bool((want != 0).any())
    assert torch.allclose(inside_push(p, upright, sizes, half, cfg.inset), want, atol=1e-12, rtol=0)
    yaw = torch.from_numpy(rng.uniform(-math.pi, math.pi, (b, n)))
    moved = p + inside_push(p, yaw, sizes, half, 0.0)
    assert inside(moved.reshape(-1, 2).numpy(), sizes.reshape(-1, 2).numpy(), yaw.reshape(-1).numpy(),
                  half.numpy(), tol=1e-9).all()


def test_bench_push_prints_both_pushes_and_their_ratio(capsys):
    # a smoke test of `lvd bench push` (one round of one call, not a timing)
    import re

    from lvdiffusor.cli import main

    assert main(["bench", "push", "--scenes", "1,3", "--calls", "1", "--rounds", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("push per call, office_vanilla, 8 objects a scene") and len(lines) == 3
    for line, scenes in zip(lines[1:], (1, 3)):
        want = rf"\s*{scenes} scenes: axis-aligned\s+\S+ ms, separating axes \(turned\)\s+\S+ ms:\s+\S+x"
        assert re.fullmatch(want, line), line


def test_the_push_over_listed_pairs_is_the_dense_sum():
    """pair_push measures each pair once, only where its offset is within the prefilter's bound;
    its push is the sum over every ordered pair of the dense penetration's half depth along its
    axis, crowded or sparse, large batch or small, and in the band where turned boxes are apart but
    within the clearance, which their footprints plus the clearance would miss."""
    for seed, spread, b in ((7, 0.1, 300), (8, 0.5, 300), (9, 0.1, 2)):
        rng = np.random.default_rng(seed)
        p = torch.from_numpy(rng.uniform(-spread, spread, (b, 8, 2)))
        sizes = torch.from_numpy(rng.uniform(0.02, 0.25, (b, 8, 2)))
        yaw = torch.from_numpy(rng.uniform(-math.pi, math.pi, (b, 8)))
        ok = torch.from_numpy(rng.random((b, 8, 8)) < 0.8)
        ok = ok & ok.transpose(1, 2)
        depth, axis = penetration(p, yaw, sizes, 0.005)
        want = ((depth * ok)[..., None] * axis / 2.0).sum(dim=2)
        assert torch.allclose(pair_push(p, yaw, sizes, ok, 0.005), want, atol=1e-15, rtol=0)
    # two 0.1 m squares at 45 degrees, 0.1472 m apart along x: their footprints (0.0707 m half
    # wide) plus the 5 mm clearance end at 0.1464 m, yet on their own axes they are within it
    p = torch.tensor([[[0.0, 0.0], [0.1472, 0.0]]], dtype=torch.float64)
    yaw = torch.full((1, 2), math.pi / 4, dtype=torch.float64)
    sizes = torch.full((1, 2, 2), 0.1, dtype=torch.float64)
    ok = torch.tensor([[[False, True], [True, False]]])
    depth, axis = penetration(p, yaw, sizes, 0.005)
    want = ((depth * ok)[..., None] * axis / 2.0).sum(dim=2)
    assert want.abs().max() > 1e-4
    assert torch.allclose(pair_push(p, yaw, sizes, ok, 0.005), want, atol=1e-15, rtol=0)
    with pytest.raises(ValueError, match="symmetric"):
        pair_push(p, yaw, sizes, torch.tensor([[[False, True], [False, False]]]), 0.005)


def test_pairs_measured_once_push_as_the_dense_penetration_wherever_the_centres_go():
    """DensePairs takes what the depths owe to the yaws alone once, each pair i < j once; its push at
    any centres is the dense penetration's summed over the ordered pairs, with coincident centres
    parted by index as the dense penetration parts them."""
    rng = np.random.default_rng(11)
    b, n = 3, 8
    sizes = torch.from_numpy(rng.uniform(0.02, 0.25, (b, n, 2)))
    yaw = torch.from_numpy(rng.uniform(-math.pi, math.pi, (b, n)))
    ok = torch.from_numpy(rng.random((b, n, n)) < 0.8)
    ok = ok & ok.transpose(1, 2)
    pairs = DensePairs(yaw.numpy(), sizes.numpy(), 0.005, PairConstants.of(ok.numpy()))
    for spread in (0.05, 0.2, 0.6):  # the same boxes moved about, crowded and apart
        p = torch.from_numpy(rng.uniform(-spread, spread, (b, n, 2)))
        depth, axis = penetration(p, yaw, sizes, 0.005)
        want = ((depth * ok)[..., None] * axis / 2.0).sum(dim=2).numpy()
        assert np.allclose(pairs.push(p.numpy()), want, atol=1e-15, rtol=0)
    p[:, 1] = p[:, 0]  # coincident centres part by index, as the dense penetration parts them
    depth, axis = penetration(p, yaw, sizes, 0.005)
    want = ((depth * ok)[..., None] * axis / 2.0).sum(dim=2).numpy()
    assert np.abs(want[:, :2]).max() > 0.01  # they do overlap
    assert np.allclose(pairs.push(p.numpy()), want, atol=1e-15, rtol=0)