"""Blobs of a foreground mask and the ways to cut a blob of touching objects into pieces."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Iterator

import numpy as np
from scipy import ndimage

_SERIAL = itertools.count()
# ndimage.label's default structure (4-connectivity), built once: label() would build it anew
# on every call, which costs as much as labelling a small blob.
CROSS = ndimage.generate_binary_structure(2, 1)


def label(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Returns ndimage.label(mask) with its default (4-connected) structure."""
    return ndimage.label(mask, structure=CROSS)


def _min_or_max3(mask: np.ndarray, op) -> np.ndarray:
    """Returns the 3 x 3 box minimum (op: logical_and) or maximum (logical_or) of a boolean
    mask, bordered as ndimage's min/max filters' default mode "reflect" does (a pixel outside
    the mask repeats the edge pixel beside it, so an edge pixel's window is its in-image
    neighbours and itself). Exactly ndimage.minimum_filter / maximum_filter(mask, size=3) on
    booleans, with a few whole-array logical operations instead of a filter pass per line."""
    out = mask.copy()
    op(out[1:], mask[:-1], out=out[1:])
    op(out[:-1], mask[1:], out=out[:-1])
    rows = out.copy()
    op(out[:, 1:], rows[:, :-1], out=out[:, 1:])
    op(out[:, :-1], rows[:, 1:], out=out[:, :-1])
    return out


def erode3(mask: np.ndarray) -> np.ndarray:
    """Returns ndimage.minimum_filter(mask, size=3) of a 2-D boolean mask."""
    return _min_or_max3(np.asarray(mask, dtype=bool), np.logical_and)


def dilate3(mask: np.ndarray) -> np.ndarray:
    """Returns ndimage.maximum_filter(mask, size=3) of a 2-D boolean mask."""
    return _min_or_max3(np.asarray(mask, dtype=bool), np.logical_or)


@dataclass(frozen=True)
class Piece:
    """A boolean mask whose top-left pixel is (v0, u0) in the image, cropped to its pixels."""

    v0: int
    u0: int
    mask: np.ndarray
    sources: tuple[int, ...] = ()  # serial numbers of the pieces a union was made of

    def __post_init__(self) -> None:
        if not self.sources:
            object.__setattr__(self, "sources", (next(_SERIAL),))

    @property
    def box(self) -> tuple[int, int, int, int]:
        h, w = self.mask.shape
        return (self.u0, self.v0, self.u0 + w, self.v0 + h)

    @classmethod
    def crop(cls, v0: int, u0: int, mask: np.ndarray) -> "Piece":
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        return cls(v0 + int(rows[0]), u0 + int(cols[0]), mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1])

    @classmethod
    def union(cls, pieces: list["Piece"]) -> "Piece":
        u0 = min(p.u0 for p in pieces)
        v0 = min(p.v0 for p in pieces)
        u1 = max(p.box[2] for p in pieces)
        v1 = max(p.box[3] for p in pieces)
        mask = np.zeros((v1 - v0, u1 - u0), dtype=bool)
        for p in pieces:
            h, w = p.mask.shape
            mask[p.v0 - v0 : p.v0 - v0 + h, p.u0 - u0 : p.u0 - u0 + w] |= p.mask
        return cls(v0, u0, mask, tuple(i for p in pieces for i in p.sources))


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Returns the mask with its holes filled: what is not connected to its box's border."""
    back, n = label(~mask)
    if n == 0:
        return mask
    # A lookup table of the labels on the border (0, the mask's own, included when the mask
    # touches it): the same as np.isin(back, border labels), in one gather.
    border = np.zeros(n + 1, dtype=bool)
    for edge in (back[0], back[-1], back[:, 0], back[:, -1]):
        border[edge] = True
    return mask | ~border[back]


def valley_cut(mask: np.ndarray, axis: int) -> list[np.ndarray]:
    """Returns the blob cut at the valleys of its profile along `axis` (0: columns), or [].

    Objects laid side by side and touching make a profile (pixels per column) that dips
    where they meet: a plate's round edge against the straight side of a knife.
    """
    profile = mask.sum(axis=axis).astype(float)
    n = len(profile)
    if n < 8:
        return []
    left = np.maximum.accumulate(profile)
    right = np.maximum.accumulate(profile[::-1])[::-1]
    ratio = profile / np.maximum(np.minimum(left, right), 1.0)
    inner = np.arange(2, n - 2)
    local = inner[(ratio[inner] <= ratio[inner - 1]) & (ratio[inner] <= ratio[inner + 1]) & (ratio[inner] < 0.5)]
    if len(local) == 0:
        return []
    cuts = [0]
    for j in local:
        if j - cuts[-1] >= 3:
            cuts.append(int(j))
    cuts.append(n)
    pieces = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        piece = np.zeros_like(mask)
        if axis == 0:
            piece[:, a:b] = mask[:, a:b]
        else:
            piece[a:b] = mask[a:b]
        if piece.any():
            pieces.append(piece)
    return pieces if len(pieces) >= 2 else []


def geometric_cuts(mask: np.ndarray) -> Iterator[list[np.ndarray]]:
    """Yields candidate partitions of a blob, as lists of boolean masks: at the valleys of
    its column and row profiles; by erosion until it falls apart, each pixel going to the
    nearest core (two round things touching); by opening with a disk, which keeps a big
    object and leaves what is thin beside it (a knife against a plate) as the residue."""
    for axis in (0, 1):
        cut = valley_cut(mask, axis)
        if cut:
            yield cut
    # One distance transform gives every erosion (and, with a second, every opening).
    depth = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
    for r in (2.5, 4.5, 7.5):
        inner = depth > r
        if not inner.any():
            break  # no seeds at this depth, nor at any greater one
        seeds, n = label(inner)
        if n >= 2:
            _, (iv, iu) = ndimage.distance_transform_edt(seeds == 0, return_indices=True)
            owner = np.where(mask, seeds[iv, iu], 0)
            yield [owner == j for j in range(1, n + 1)]
            break
    for r in (4.5, 8.5):
        core = depth > r
        if not core.any():
            break
        body = mask & (ndimage.distance_transform_edt(~core) <= r)
        rest = dilate3(erode3(mask & ~body)) & mask & ~body
        lab_b, nb = label(body)
        lab_r, nr = label(rest)
        if nb + nr >= 2:
            yield [lab_b == j for j in range(1, nb + 1)] + [lab_r == j for j in range(1, nr + 1)]
