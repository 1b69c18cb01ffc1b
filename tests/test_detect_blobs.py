"""Blob cuts and hole filling on hand-drawn masks."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from lvdiffusor.detect.blobs import Piece, dilate3, erode3, fill_holes, geometric_cuts, valley_cut


def disc_and_bar() -> np.ndarray:
    """A disc of radius 20 with a 6-pixel bar touching its right edge, 60 rows tall."""
    v, u = np.mgrid[0:60, 0:56]
    mask = (u - 20) ** 2 + (v - 30) ** 2 <= 20**2
    mask[:, 40:46] = True
    return mask


def test_valley_cut_separates_a_bar_from_a_disc():
    pieces = valley_cut(disc_and_bar(), axis=0)
    assert len(pieces) == 2
    bar = max(pieces, key=lambda p: p[:, 41:].sum())
    assert bar[:, 42:46].all() and not bar[:, :35].any()
    assert sum(p.sum() for p in pieces) == disc_and_bar().sum()


def test_valley_cut_leaves_a_rectangle_whole():
    assert valley_cut(np.ones((30, 40), bool), axis=0) == []


def test_erosion_cut_separates_two_touching_discs():
    v, u = np.mgrid[0:40, 0:80]
    mask = ((u - 20) ** 2 + (v - 20) ** 2 <= 18**2) | ((u - 57) ** 2 + (v - 20) ** 2 <= 18**2)
    sizes = [sorted(int(p.sum()) for p in cut) for cut in geometric_cuts(mask) if len(cut) == 2]
    assert any(abs(a - b) < 0.1 * a for a, b in sizes)


def test_fill_holes_fills_a_ring_but_not_a_notch():
    ring = np.ones((9, 9), bool)
    ring[3:6, 3:6] = False
    assert fill_holes(ring).all()
    notch = ring.copy()
    notch[4, 6:] = False  # the hole now reaches the border
    assert not fill_holes(notch)[4, 4]


def test_piece_union_and_crop():
    a = Piece.crop(10, 20, np.pad(np.ones((2, 3), bool), 1))
    assert a.box == (21, 11, 24, 13)
    b = Piece(15, 21, np.ones((4, 2), bool))
    u = Piece.union([a, b])
    assert u.box == (21, 11, 24, 19)
    assert int(u.mask.sum()) == 6 + 8 and set(u.sources) == set(a.sources) | set(b.sources)


def test_erode3_and_dilate3_are_ndimage_min_and_max_filters():
    # Every shape down to one pixel wide, including the borders ("reflect" mode).
    rng = np.random.default_rng(0)
    for _ in range(500):
        h, w = rng.integers(1, 12, size=2)
        mask = rng.random((h, w)) < rng.random()
        assert np.array_equal(erode3(mask), ndimage.minimum_filter(mask, size=3))
        assert np.array_equal(dilate3(mask), ndimage.maximum_filter(mask, size=3))


def test_fill_holes_is_isin_of_the_border_labels():
    rng = np.random.default_rng(1)
    for _ in range(300):
        mask = rng.random(tuple(rng.integers(1, 14, size=2))) < 0.6
        back, n = ndimage.label(~mask)
        border = np.unique(np.concatenate([back[0], back[-1], back[:, 0], back[:, -1]]))
        expected = mask if n == 0 else mask | ~np.isin(back, border)
        assert np.array_equal(fill_holes(mask), expected)
