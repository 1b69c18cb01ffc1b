"""The embedded pixel detector: background model, connected components, shape/colour classifier.

It sees only the PNG's pixels and the domain config (vocabulary with size ranges, workspace).

1. Background. The table is one material under smooth light: its texture (wood grain, planks,
   seams), the lighting gradient, the vignette and the soft shadows all scale the three colour
   channels together. So in log colour, the table's chroma (log RGB minus its mean) is one
   constant over the image, estimated as the median of the image's own chroma; its brightness
   varies and is modelled as a quadratic surface (light) plus one offset per pixel row (planks
   and seams run along the rows), both fitted robustly on the pixels whose chroma is the table's.
2. Foreground: a pixel whose chroma is far from the table's, or which is brighter or darker
   than the table model by more than its texture and shadows can explain. The mask is opened
   (noise, seams) and labelled into connected components (scipy.ndimage), holes filled.
3. Touching objects: each blob is cut in the ways that can separate objects laid against
   each other (at the valleys of its row or column profile; by erosion, each pixel going to
   the nearest core; by opening with a disk, which keeps a plate and leaves the knife beside
   it; by two colour clusters), and a cut is kept when its pieces fit the vocabulary's sizes
   better. Pieces of one object drawn apart in a column (a fork's head above its handle) are
   merged when together they fit better than either does read its best way (a pen askew fits
   along its own box, so two pens askew side by side stay two pens); cuts are judged after that
   merge. A piece is read along its smallest box as a turned object is: less each category's
   own blur widening.
4. Orientation: a blob whose smallest enclosing rectangle (lvdiffusor.geometry.min_area_rect of
   its boundary pixels' corners) is turned away from the image axes, and smaller than its
   upright box, is a turned object: its pixels are turned back upright (scipy.ndimage.rotate) and
   classified in each of the four quarter turns; the best fit gives the category and the yaw
   (the rectangle's angle and that quarter turn, folded by the category's symmetry). Any other
   blob is read on its upright box and, when its smallest box is turned at all, along that box
   with its pixels turned back (a knife 3 degrees off is as wide upright as a fork), each as it
   lies, a half turn and a quarter turn away: the best fit wins, the upright box on a tie. A cup
   or mug gets its heading from its handle. Cuts and merges judge a piece by its upright or its
   smallest box, either way round, so a turned piece is not cut for misfitting upright.
5. Classification: the size in metres against the vocabulary's size ranges (a strong cue),
   plus shape and colour features (fill ratio, fill of the four border bands, brightness,
   dark fraction, saturation, solidity) scored against per-category prototypes (mean and
   spread) fitted on rendered scenes whose seeds are disjoint from the tests'
   (pixel_prototypes.json, written by `python -m lvdiffusor.jobs.fit_prototypes`). A size read
   along a turned box is taken less each category's own blur widening along its own axes, where
   the fit measured it (a thin pen's width widens more than a phone's).
6. The photo is the workspace: a turned box that leaves it by at most border_px (its blur edge
   and the pixel grid) is moved in.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np
from PIL import Image
from scipy import ndimage

from lvdiffusor.detect.base import DetectorError
from lvdiffusor.detect.blobs import Piece, dilate3, erode3, fill_holes, geometric_cuts, label
from lvdiffusor.detect.config import PixelsConfig, load_detector_config
from lvdiffusor.detect.sizes import log_size_ranges, size_misfit
from lvdiffusor.domains import Domain
from lvdiffusor.geometry import angular_distance, fold_yaw, footprints, min_area_rect
from lvdiffusor.scene import PixelFrame, SceneObject

PROTOTYPES_FILE = Path(__file__).with_name("pixel_prototypes.json")
FEATURES = ("fill", "top", "bottom", "left", "right", "gray", "dark", "saturation", "solid")


@dataclass(frozen=True)
class Component:
    """One segmented blob: its pixel box (u0, v0, u1, v1 exclusive) and its features."""

    box: tuple[int, int, int, int]
    area: int
    features: np.ndarray  # in FEATURES order
    piece: Piece | None = None  # its pixels (for the oriented box)
    turned: tuple[np.ndarray, np.ndarray, float] | None = None  # its smallest box when turned (_turned_box)


@dataclass(frozen=True)
class Segmentation:
    """The foreground of one image and what the classifier needs from it."""

    labels: np.ndarray  # int32 (H, W), 0 = table; holes are filled per blob later
    count: int
    rgb: np.ndarray  # float32 (H, W, 3) in [0, 1]
    solid: np.ndarray  # bool (H, W): foreground before holes were filled
    gray: np.ndarray  # float32 (H, W): mean of the channels, in [0, 1]
    saturation: np.ndarray  # float32 (H, W): (max - min) / max of the channels


def _quadratic_basis(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)


class PixelDetector:
    """Segments and classifies the objects of a top-down image of the domain's workspace."""

    name = "pixels"
    yaw_known = True  # oriented boxes: a detection's yaw is measured
    parallel = True  # a pure function of the image: stage detect may use worker processes

    def __init__(self, cfg: Mapping | PixelsConfig, domain: Domain, prototypes: Mapping | None = None):
        cfg = load_detector_config(cfg)
        self.domain = domain
        self.chroma_threshold = cfg.chroma_threshold
        self.bright_threshold = cfg.bright_threshold
        self.dark_threshold = cfg.dark_threshold
        self.min_area_m2 = cfg.min_area_m2
        self.min_confidence = cfg.min_confidence
        self.max_misfit = cfg.max_misfit
        self.split_misfit = cfg.split_misfit
        self.good_fit = cfg.good_fit
        self.atypical = cfg.atypical
        self.size_scale = cfg.size_scale
        self.gap_m = cfg.column_gap_m
        self.turn_min = math.radians(cfg.turn_min_deg)
        self.turn_gain = cfg.turn_min_gain
        self.border_px = cfg.border_px
        # The categories with a heading to read (a cup's handle): the only ones a quarter turn changes.
        # The categories a quarter turn changes (all but the round ones).
        self._turnable_categories = [i for i, c in enumerate(domain.categories) if domain.symmetry(c) != "full"]
        protos = prototypes if prototypes is not None else load_prototypes(cfg.prototypes)
        if domain.scenario not in protos.get("scenarios", {}):
            raise DetectorError(
                f"pixel prototypes have no scenario {domain.scenario!r}; "
                "fit them with `python -m lvdiffusor.jobs.fit_prototypes`"
            )
        table = protos["scenarios"][domain.scenario]
        missing = [c for c in domain.categories if c not in table]
        if missing:
            raise DetectorError(f"pixel prototypes lack category {missing[0]!r} of {domain.name}")
        self.edge_px = float(protos.get("edge_px", {}).get(domain.scenario, 0.0))
        # A turned object was drawn turned and resampled: its box is widened more (prototypes
        # fitted on upright photos only have no figure for it, and use edge_px).
        self.edge_turned_px = float(protos.get("edge_turned_px", {}).get(domain.scenario, self.edge_px))
        # And each category's own, along its width and its length where it was measured: the blur
        # and the resampling widen a thin pen's width more than a book's (fit_prototypes).
        self.edge_turned_own = np.array([table[c].get("edge_turned", [self.edge_turned_px] * 2)
                                         for c in domain.categories], dtype=np.float64).reshape(-1, 2)
        self.mean = np.array([table[c]["mean"] for c in domain.categories], dtype=np.float64)
        self.std = np.array([table[c]["std"] for c in domain.categories], dtype=np.float64)
        self._log_ranges = log_size_ranges(domain)  # size_misfit's, computed once
        self._grids: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._smallest: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray, float]] = {}
        self._fits: dict[tuple[tuple[int, ...], float], np.ndarray] = {}

    # --- segmentation -----------------------------------------------------------------------

    def segment(self, image: Image.Image) -> Segmentation:
        """Returns the labelled foreground of an image."""
        rgb8 = np.asarray(image if image.mode == "RGB" else image.convert("RGB"))
        rgb = rgb8.astype(np.float32) * np.float32(1 / 255)
        # Channel planes, contiguous: reductions over a trailing axis of 3 are slow in numpy.
        planes = [np.ascontiguousarray(rgb[..., c]) for c in range(3)]
        # No smoothing: it would bridge the one-pixel gaps between objects laid side by side;
        # the opening below removes the isolated noisy pixels instead. The arrays are updated
        # in place (the same float32 operations, in the same order, with fewer passes over
        # fresh memory): log(c + 0.02), then its chroma, then its distance to the table's.
        chroma = [c + np.float32(0.02) for c in planes]
        for lc in chroma:
            np.log(lc, out=lc)
        bright = chroma[0] + chroma[1]
        bright += chroma[2]
        bright *= np.float32(1 / 3)
        for lc in chroma:
            np.subtract(lc, bright, out=lc)
        table_chroma = [np.float32(np.median(c[::3, ::3])) for c in chroma]
        for c, t in zip(chroma, table_chroma):
            np.square(np.subtract(c, t, out=c), out=c)
        dist2 = chroma[0]
        dist2 += chroma[1]
        dist2 += chroma[2]
        table = dist2 < np.float32(self.chroma_threshold**2)
        rel = bright - self._table_brightness(bright, table)
        fg = ~table
        fg |= rel > self.bright_threshold
        fg |= rel < -self.dark_threshold
        # A 3 x 3 opening (min then max filter; see blobs.erode3).
        fg = dilate3(erode3(fg))
        labels, count = label(fg)
        top = np.maximum(planes[0], planes[1])
        np.maximum(top, planes[2], out=top)
        low = np.minimum(planes[0], planes[1])
        np.minimum(low, planes[2], out=low)
        gray = planes[0] + planes[1]
        gray += planes[2]
        gray *= np.float32(1 / 3)
        saturation = np.subtract(top, low, out=low)
        saturation /= np.add(top, np.float32(1e-3), out=top)
        return Segmentation(labels.astype(np.int32, copy=False), int(count), rgb, fg, gray, saturation)

    def _table_brightness(self, bright: np.ndarray, table: np.ndarray) -> np.ndarray:
        """Returns the table's log brightness at every pixel: light surface plus row offsets."""
        h, w = bright.shape
        basis, gu, gv = self._light_grid(h, w)
        samples = bright[::4, ::4].ravel()
        keep = table[::4, ::4].ravel()
        coef = np.zeros(6)
        for _ in range(3):  # trimmed least squares: drop what the light model cannot explain
            if keep.sum() < 12:
                break
            a = basis[keep]
            coef = np.linalg.solve(a.T @ a + 1e-9 * np.eye(6), a.T @ samples[keep])
            resid = samples - basis @ coef
            scale = 1.4826 * np.median(np.abs(resid[keep])) + 1e-3
            keep = keep & (np.abs(resid) < 3.0 * scale)
        c = coef.astype(np.float32)
        light = (c[0] + c[1] * gu + c[3] * gu * gu)[None, :] + (c[2] * gv + c[5] * gv * gv)[:, None]
        light += (c[4] * gv)[:, None] * gu[None, :]
        # Planks and seams run along the rows: one offset per row, from its table pixels
        # (clipped, so grain and noise cannot drag it; rows hidden by objects keep 0).
        resid = np.subtract(bright, light)
        np.clip(resid, np.float32(-0.3), np.float32(0.3), out=resid)
        resid[~table] = 0
        n = np.count_nonzero(table, axis=1)
        rows = np.where(n >= 8, resid.sum(axis=1) / np.maximum(n, 1), 0.0).astype(np.float32)
        light += rows[:, None]
        return light

    def _light_grid(self, h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns the light model's sample basis and its float32 image coordinates gu, gv
        for an h x w image: the same for every image of one size, so computed once."""
        grid = self._grids.get((h, w))
        if grid is None:
            v, u = np.mgrid[0:h:4, 0:w:4]
            basis = _quadratic_basis((u / w - 0.5).ravel(), (v / h - 0.5).ravel())
            gu = (np.arange(w) / w - 0.5).astype(np.float32)
            gv = (np.arange(h) / h - 0.5).astype(np.float32)
            grid = self._grids[(h, w)] = (basis, gu, gv)
        return grid

    # --- components -------------------------------------------------------------------------

    def components(self, seg: Segmentation) -> list[Component]:
        """Returns the objects' components: blobs of touching objects split, and the
        fragments of one object (a fork's head above its handle) merged."""
        ppm = seg.labels.shape[1] / self.domain.ws.width
        min_area = self.min_area_m2 * ppm * ppm
        self._smallest = {}  # this image's pieces' smallest boxes (_box_of), by piece
        self._fits = {}  # and their size misfits (_piece_fit), by piece and scale
        gray = seg.gray
        # Every blob's area from one pass over the labels, instead of a mask per label.
        areas = np.bincount(seg.labels.ravel(), minlength=seg.count + 1)
        blobs: list[Piece] = []
        for k, sl in enumerate(ndimage.find_objects(seg.labels), start=1):
            if sl is not None and areas[k] >= min_area:
                blobs.append(Piece(sl[0].start, sl[1].start, fill_holes(seg.labels[sl] == k)))
        pieces = list(blobs)
        # The merge of the current pieces, kept until a cut changes them (it is what each
        # blob's "before" is judged on), and the features of the blobs computed on the way.
        merged_now = self._merge_fragments(pieces, ppm)
        comps: dict[tuple[int, ...], Component] = {}
        for blob in blobs:
            if np.count_nonzero(blob.mask) < 2 * min_area:
                continue  # too small to hold two objects
            split = self._split(blob, seg, min_area)
            comp = comps[blob.sources] = self._component(blob, seg, gray)
            colours = (2, 3) if self._atypical_as_read(comp, seg) or self._may_carry(blob, ppm) else ()
            # The colour cuts are made only when judged: once a cut fits perfectly (a misfit
            # is >= 0, so `after < best_after` cannot hold again) no later cut can replace it.
            cuts = itertools.chain([split], (self._colour_split(blob, seg, min_area, k) for k in colours))
            i = next(j for j, p in enumerate(pieces) if p is blob)
            before = self._worst_fit(merged_now, [blob], ppm)
            best, best_after, best_merged = None, np.inf, merged_now
            for parts in cuts:
                if best_after == 0.0:
                    break
                if not parts:
                    continue
                # Judge a cut by how its pieces fit once fragments are merged: the head of a
                # fork cut off a plate fits nothing alone, but does with the handle below it.
                trial = pieces[:i] + parts + pieces[i + 1 :]
                merged = self._merge_fragments(trial, ppm)
                ids = {i for q in parts for i in q.sources}
                if self._nested([p for p in merged if ids & set(p.sources)], ppm):
                    continue  # a rim around its own centre is one object, not two
                after = self._worst_fit(merged, parts, ppm)
                if (after < before or (after <= self.good_fit and before <= self.split_misfit)) and after < best_after:
                    best, best_after, best_merged = trial, after, merged
            if best is not None:
                pieces, merged_now = best, best_merged
        merged_now, turned = self._merge_turned_fragments(merged_now, ppm)
        return [replace(comps[p.sources], turned=turned[p.sources]) if p.sources in comps
                else self._component(p, seg, gray, turned[p.sources]) for p in merged_now]

    def _box_of(self, piece: Piece) -> tuple[np.ndarray, np.ndarray, float]:
        """Returns _smallest_box(piece), measured once per piece of the image in hand."""
        box = self._smallest.get(piece.sources)
        if box is None:
            box = self._smallest[piece.sources] = _smallest_box(piece)
        return box

    def _turned_box(self, piece: Piece, box: tuple[np.ndarray, np.ndarray, float] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Returns the smallest box of a turned piece (centre, extents, angle in image pixels;
        `box` when already measured), or None for an upright one: turned by less than
        turn_min_deg, or no smaller than its upright box by turn_min_gain. A piece that fills
        more of its upright box than that is upright without measuring (its smallest box holds
        all its pixels)."""
        h, w = piece.mask.shape
        if np.count_nonzero(piece.mask) > (1.0 - self.turn_gain) * h * w:
            return None
        centre, ext, angle = box if box is not None else self._box_of(piece)
        if abs(angle) < self.turn_min or ext[0] * ext[1] > (1.0 - self.turn_gain) * h * w:
            return None
        return centre, ext, angle

    def _merge_turned_fragments(self, pieces: list[Piece], ppm: float) -> tuple[list[Piece], dict]:
        """Returns the pieces with those of one turned object drawn apart joined (a fork's head
        beside its handle when the fork lies askew), and {piece.sources: _turned_box} of the
        pieces returned. Joined are two turned pieces at most column_gap_m apart, turned alike
        (within 5 degrees), whose union's smallest box is turned alike too and fits a category
        better than either piece does, each read as a turned box is (_turned_misfit: two pens askew
        side by side, each widened by its blur, fitted a phone together). Upright pieces are left
        to _merge_fragments, so an upright table reads as it did."""
        turned = {p.sources: self._turned_box(p) for p in pieces}
        boxes = {k: (b[1], b[2]) for k, b in turned.items() if b is not None}
        if len(boxes) < 2:
            return pieces, turned
        gap = self.gap_m * ppm
        tol = math.radians(5.0)

        def alike(a: float, b: float) -> bool:
            d = abs(a - b) % (math.pi / 2)
            return min(d, math.pi / 2 - d) <= tol

        def fit(ext) -> float:
            return float(self._turned_misfit(ext, ppm).min())

        out = list(pieces)
        changed = True
        while changed:
            changed = False
            for a, b in itertools.combinations([p for p in out if p.sources in boxes], 2):
                (ea, aa), (eb, ab) = boxes[a.sources], boxes[b.sources]
                if not alike(aa, ab) or _box_gap(a, b) > gap:
                    continue
                union = Piece.union([a, b])
                measured = self._box_of(union)
                _, eu, au = measured
                if alike(au, aa) and fit(eu) < min(fit(ea), fit(eb)):
                    out = [p for p in out if p is not a and p is not b] + [union]
                    boxes[union.sources] = (eu, au)
                    turned[union.sources] = self._turned_box(union, measured)
                    changed = True
                    break
        return out, turned

    def _nested(self, pieces: list[Piece], ppm: float) -> bool:
        """Returns whether one piece's box lies mostly inside another's, unless the two fit
        a pair the domain stacks on purpose (a cup on its saucer)."""
        for a in pieces:
            for b in pieces:
                au0, av0, au1, av1 = a.box
                bu0, bv0, bu1, bv1 = b.box
                inter = max(min(au1, bu1) - max(au0, bu0), 0) * max(min(av1, bv1) - max(av0, bv0), 0)
                if a is not b and inter > 0.6 * (au1 - au0) * (av1 - av0) and not self._stacked(a, b, ppm):
                    return True
        return False

    def _may_carry(self, blob: Piece, ppm: float) -> bool:
        """Returns whether a blob fits a category something may stand on (a saucer)."""
        size = (np.array(blob.box[2:], float) - blob.box[:2] - 2 * self.edge_px) / ppm
        misfit = self._size_misfit(size)[0]
        cats = self.domain.categories
        return any(misfit[cats.index(b)] <= self.good_fit for b in set(self.domain.stacking.values()))

    def _stacked(self, top: Piece, base: Piece, ppm: float) -> bool:
        """Returns whether `top` fits a category that the domain lets stand on one `base` fits."""
        misfit = np.stack([self._piece_fit(top, ppm), self._piece_fit(base, ppm)])
        cats = self.domain.categories
        return any(
            misfit[0, cats.index(t)] <= self.good_fit and misfit[1, cats.index(b)] <= self.good_fit
            for t, b in self.domain.stacking.items()
        )

    def _size_misfit(self, sizes: np.ndarray) -> np.ndarray:
        """Returns size_misfit(sizes, domain), with the ranges' logs computed once."""
        return size_misfit(sizes, self.domain, self._log_ranges)

    def _worst_fit(self, merged: list[Piece], members: list[Piece], ppm: float) -> float:
        """Returns the worst size misfit among the merged pieces that hold any of `members`."""
        ids = {i for m in members for i in m.sources}
        width_px = round(ppm * self.domain.ws.width)
        return self._pieces_misfit([p for p in merged if ids & set(p.sources)], width_px)

    def _piece_fit(self, piece: Piece, ppm: float) -> np.ndarray:
        """Returns the (C,) size misfit of a piece by its upright box, or by its smallest box where
        that fits better (a cup turned on its saucer; read as the turned reading reads it,
        _turned_misfit), either way round."""
        key = (piece.sources, ppm)
        fit = self._fits.get(key)
        if fit is not None:
            return fit
        u0, v0, u1, v1 = piece.box
        fit = self._either_misfit((np.array([u1 - u0, v1 - v0], float) - 2 * self.edge_px) / ppm)[0]
        if fit.min() > self.good_fit and np.count_nonzero(piece.mask) < 0.97 * piece.mask.size:
            fit = np.minimum(fit, self._turned_misfit(self._box_of(piece)[1], ppm))
        fit.setflags(write=False)  # shared by every later call on this piece
        self._fits[key] = fit
        return fit

    def _pieces_misfit(self, pieces: list[Piece], width_px: int) -> float:
        """Returns the worst over pieces of each piece's best size misfit over the vocabulary
        (_piece_fit: a knife askew cut off a plate fits a knife only along its own axes; 0 for
        no piece)."""
        ppm = width_px / self.domain.ws.width
        return max((float(self._piece_fit(p, ppm).min()) for p in pieces), default=0.0)

    def _turned_misfit(self, ext, ppm: float) -> np.ndarray:
        """Returns the (C,) misfit of a turned box of `ext` pixels as the turned reading measures it
        (turned_sizes: less each category's own widening), either way round."""
        ext = np.asarray(ext, dtype=np.float64)
        return np.minimum(self.turned_sizes(ext, ppm)[1], self.turned_sizes(ext[::-1], ppm)[1])

    def _either_misfit(self, sizes: np.ndarray) -> np.ndarray:
        """Returns the (N, C) size misfit of boxes as they lie or a quarter turn away, the better
        (a knife lying across the image is as good a knife): how cuts and merges judge pieces."""
        sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
        return np.minimum(self._size_misfit(sizes), self._size_misfit(sizes[:, ::-1]))

    def _merge_fragments(self, pieces: list[Piece], ppm: float) -> list[Piece]:
        """Returns the pieces with those of one object drawn apart joined: stacked in a
        column or lying in a row, a few pixels apart, and together of a size that fits the
        vocabulary better than either alone, each read its best way (_piece_fit: by its upright
        box, or by its smallest box when it lies askew)."""
        n = len(pieces)
        if n < 2:
            return pieces
        boxes = np.array([p.box for p in pieces], dtype=float)
        mis = self._size_misfit((boxes[:, 2:] - boxes[:, :2]) / ppm).min(axis=1)
        gap = self.gap_m * ppm
        # The pairs (a, b) to consider, as (n, n) arrays, a the row: b starts just below a
        # and the two overlap enough in u. np.nonzero lists them in the (a, b) loop order.
        # Or b starts just right of a and the two overlap enough in v: an object lying across
        # the image (a knife at a quarter turn, its handle apart from its blade).
        u0, v0, u1, v1 = boxes.T
        pairs = np.zeros((n, n), dtype=bool)
        in_row = np.zeros((n, n), dtype=bool)
        for a0, a1, b0, b1 in ((v0, v1, u0, u1), (u0, u1, v0, v1)):
            after = (a1[:, None] <= a0[None, :] + 1) & (a0[None, :] - a1[:, None] <= gap)
            overlap = np.minimum(b1[:, None], b1[None, :]) - np.maximum(b0[:, None], b0[None, :])
            span = b1 - b0
            found = after & ~(overlap < 0.6 * np.minimum(span[:, None], span[None, :]))
            in_row |= found & ~pairs
            pairs |= found
        np.fill_diagonal(pairs, False)
        pa, pb = np.nonzero(pairs)
        group = list(range(n))
        if len(pa):
            union = np.stack([np.maximum(u1[pa], u1[pb]) - np.minimum(u0[pa], u0[pb]),
                              np.maximum(v1[pa], v1[pb]) - np.minimum(v0[pa], v0[pb])], axis=1) / ppm
            # A row's union may be an object lying across (a fork's head beside its handle): it
            # fits as it lies or a quarter turn away (_either_misfit); a column's fits as it lies.
            fit = self._size_misfit(union)
            row = in_row[pa, pb]
            if row.any():
                fit[row] = np.minimum(fit[row], self._size_misfit(union[row][:, ::-1]))
            better = fit.min(axis=1) < np.minimum(mis[pa], mis[pb])
            # A piece turned away from the image axes misfits by its upright box; judged by its
            # own box too (_piece_fit) it may fit already (two pens askew side by side).
            for j in np.flatnonzero(better):
                own = min(float(self._piece_fit(pieces[i], ppm).min()) for i in (pa[j], pb[j]))
                better[j] = fit[j].min() < own
            for a, b in zip(pa[better].tolist(), pb[better].tolist()):
                ga, gb = group[a], group[b]
                group = [ga if g == gb else g for g in group]
        out = []
        for g in dict.fromkeys(group):
            members = [pieces[i] for i in range(n) if group[i] == g]
            out.append(members[0] if len(members) == 1 else Piece.union(members))
        return out

    def _component(self, piece: Piece, seg: Segmentation, gray: np.ndarray,
                   turned: tuple[np.ndarray, np.ndarray, float] | None = None) -> Component:
        area, feats = _features(*_piece_arrays(piece, seg, gray))
        return Component(piece.box, area, feats, piece, turned)

    def _split(self, blob: Piece, seg: Segmentation, min_area: float) -> list[Piece]:
        """Returns the pieces of the cut of a blob whose pieces fit the vocabulary best by
        size, or [] when no cut gives two pieces.

        Two ways to cut: erosion until the blob falls apart, each pixel going to the nearest
        piece (two round things touching); and opening with a disk, which keeps a big object
        and leaves what is thin beside it (a knife against a plate) as the residue.
        """
        best, best_fit = [], np.inf
        for cut in geometric_cuts(blob.mask):
            parts = [Piece.crop(blob.v0, blob.u0, q) for q in cut if np.count_nonzero(q) >= min_area]
            if len(parts) < 2:
                continue
            fit = self._pieces_misfit(parts, seg.labels.shape[1])
            if fit < best_fit:
                best, best_fit = parts, fit
                if fit == 0.0:
                    break  # a perfect fit (misfits are >= 0): no later cut can beat it
        return best

    def _atypical(self, comp: Component) -> bool:
        """Returns whether a blob looks like no category (a likely merge of two objects)."""
        z2 = (((comp.features[None, :] - self.mean) / self.std) ** 2).mean(axis=1)
        return bool(z2.min() > self.atypical)

    def _atypical_as_read(self, comp: Component, seg: Segmentation) -> bool:
        """Returns whether a blob looks like no category however it is read: on its upright box,
        and, where it is a turned box-like blob (its smallest box turned, and filled as an ellipse
        does not fill its box), along that box turned back at each quarter turn (a
        keyboard askew fills its upright box as no keyboard does, but read turned back it is a
        keyboard). Its colours are its own pixels' either way, so a fork on a napkin stays atypical."""
        if not self._atypical(comp):
            return False
        _, ext, angle = self._box_of(comp.piece)
        if abs(angle) < SLIGHT_MIN or np.count_nonzero(comp.piece.mask) < ROUNDISH_FILL * ext[0] * ext[1]:
            return True  # upright, or not one box-like object (two objects together rarely fill their box)
        return all(self._atypical(_turned_component(comp, m)) for m in self._upright_patches(comp, seg, angle))

    def _colour_split(self, blob: Piece, seg: Segmentation, min_area: float, k: int = 2) -> list[Piece]:
        """Returns the pieces of a blob cut by colour (k clusters of its pixels: a fork on a
        red napkin, a cup on its saucer), or [] when they do not make two pieces."""
        from scipy.cluster.vq import kmeans2

        h, w = blob.mask.shape
        pix = seg.rgb[blob.v0 : blob.v0 + h, blob.u0 : blob.u0 + w][blob.mask].astype(np.float64)
        step = max(len(pix) // 1500, 1)
        # check_finite=False: colours in [0, 1] are finite, so the check could only pass.
        centres, _ = kmeans2(np.ascontiguousarray(pix[::step]), k, minit="++", seed=0, check_finite=False)
        # Each blob pixel goes to its nearest centre (pixels outside the blob own nothing):
        # its squared distance to each centre, one (N, 3) array at a time (cache-sized).
        dist = np.stack([((pix - c) ** 2).sum(-1) for c in centres], axis=-1)
        owner = np.zeros((h, w), dtype=np.intp)
        owner[blob.mask] = dist.argmin(axis=-1) + 1
        pieces = []
        for j in range(1, k + 1):
            mine = owner == j
            part = dilate3(erode3(mine)) & mine
            lab, n = label(part)
            sizes = np.bincount(lab.ravel(), minlength=n + 1)
            for i in np.flatnonzero(sizes[1:] >= min_area) + 1:
                # Grown by a pixel within the blob: where a piece borders the blob's other colour
                # it has no blur halo, which the size correction (edge_px) takes off every side; a
                # cup cut from its saucer would read a few millimetres too small for a cup.
                pieces.append(Piece.crop(blob.v0, blob.u0, dilate3(lab == i) & blob.mask))
        pieces = self._absorb_enclosed(pieces, seg.labels.shape[1] / self.domain.ws.width)
        return pieces if len(pieces) >= 2 else []

    def _absorb_enclosed(self, pieces: list[Piece], ppm: float) -> list[Piece]:
        """Returns the pieces of a colour cut with each piece that lies within another's outline
        joined to the smallest such piece (a cup's dark drink inside its rim), unless the two fit
        a pair the domain stacks (the cup on its saucer), smallest pieces first."""
        while True:
            fills = [fill_holes(p.mask) for p in pieces]
            areas = [int(np.count_nonzero(f)) for f in fills]
            for i in sorted(range(len(pieces)), key=areas.__getitem__):
                p = pieces[i]
                u0, v0, u1, v1 = p.box
                around = [j for j, q in enumerate(pieces) if areas[j] > areas[i]
                          and q.u0 <= u0 and q.v0 <= v0 and u1 <= q.box[2] and v1 <= q.box[3]
                          and np.count_nonzero(fills[j][v0 - q.v0 : v1 - q.v0, u0 - q.u0 : u1 - q.u0] & p.mask)
                          >= ENCLOSED * np.count_nonzero(p.mask)]
                if around:
                    j = min(around, key=areas.__getitem__)
                    if not self._stacked(p, pieces[j], ppm):
                        pieces = [q for n, q in enumerate(pieces) if n not in (i, j)] + [Piece.union([p, pieces[j]])]
                        break
            else:
                return pieces

    # --- classification ---------------------------------------------------------------------

    def turned_sizes(self, wh_px, ppm: float) -> tuple[np.ndarray, np.ndarray]:
        """Returns the (C, 2) sizes in metres that a turned box of `wh_px` pixels along the object's
        own width and length reads as for each category, less that category's widening
        (edge_turned_own), and the (C,) misfit of each category against its own reading."""
        sizes = np.maximum(np.asarray(wh_px, dtype=np.float64)[None] - 2 * self.edge_turned_own, 1.0) / ppm
        return sizes, np.diagonal(self._size_misfit(sizes)).copy()

    def measured_size(self, comp: Component, ppm: float) -> np.ndarray:
        """Returns (width, height) in metres, corrected for the blur that widens silhouettes."""
        u0, v0, u1, v1 = comp.box
        return np.maximum(np.array([u1 - u0, v1 - v0], float) - 2 * self.edge_px, 1.0) / ppm

    def misfit(self, comp: Component, ppm: float) -> np.ndarray:
        """Returns the (C,) size misfit of a component against each category's range."""
        return self._size_misfit(self.measured_size(comp, ppm))[0]

    def scores(self, comp: Component, ppm: float) -> np.ndarray:
        """Returns the (C,) log-score of each category: size fit plus feature likelihood."""
        return self._scores(comp, self.misfit(comp, ppm))

    def _scores(self, comp: Component, misfit: np.ndarray) -> np.ndarray:
        """Returns scores(comp, ppm) given the component's misfit(comp, ppm)."""
        z = (comp.features[None, :] - self.mean) / self.std
        shape = -0.5 * (z**2).sum(axis=1) - np.log(self.std).sum(axis=1)
        size = -((misfit / self.size_scale) ** 2)
        return size + shape

    def detect(self, image: Image.Image) -> list[SceneObject]:
        """Returns the objects found in the image (metres, table frame), best confidence first."""
        frame = PixelFrame.for_image(self.domain.ws, image.width)
        seg = self.segment(image)
        out = []
        for comp in self.components(seg):
            obj = self._detect_turned(comp, seg, frame, *comp.turned) if comp.turned is not None else None
            if obj is not None:
                out.append(obj)
                continue
            obj = self._read_upright(comp, seg, frame)
            if obj is not None:
                out.append(obj)
        return sorted((self._inside(o, frame) for o in out), key=lambda o: -o.confidence)

    def _inside(self, obj: SceneObject, frame: PixelFrame) -> SceneObject:
        """Returns a turned object whose box leaves the workspace by at most border_px moved the
        least so that it lies inside (the photo is the workspace: every pixel of the object is in
        it, and its smallest box, widened by the blur and read off the pixel grid, pokes out by a
        pixel at the table's edge); any other object as it is (one further out keeps its place,
        and the dataset reports it as outside the workspace)."""
        ws = self.domain.ws
        if obj.yaw == 0.0 or ws.contains(obj):
            return obj
        half = footprints([[obj.width, obj.height]], [obj.yaw])[0] / 2.0
        xy = np.array([obj.x, obj.y])
        overhang = float(np.max(np.abs(xy) + half - ws.half_extent))
        if overhang * frame.pixels_per_metre > self.border_px:
            return obj
        x, y = ws.clip_centres(xy[None], 2.0 * half[None])[0]
        return replace(obj, x=float(x), y=float(y))

    def _upright_patches(self, comp: Component, seg: Segmentation, angle: float) -> list[np.ndarray]:
        """Returns the blob's mask turned back upright by its smallest box's image angle, then by
        each quarter turn k = 0..3 (counter-clockwise on the table). Only the mask is turned: the
        colour features are the blob's own pixels' either way (_turned_component)."""
        piece = comp.piece
        mask = np.pad(piece.mask, 2).astype(np.float32)
        deg = math.degrees(angle)  # ndimage turns counter-clockwise as shown; the image's v runs down
        m = ndimage.rotate(mask, deg, order=1, reshape=True) > 0.5
        if not m.any():
            return []
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        m = m[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        return [np.ascontiguousarray(np.rot90(m, k)) for k in range(4)]

    def _detect_turned(self, comp: Component, seg: Segmentation, frame: PixelFrame, centre: np.ndarray,
                       ext: np.ndarray, angle: float) -> SceneObject | None:
        """Returns the object of a turned blob: the quarter turn of its upright pixels that a
        category fits best, at the smallest box's centre, with that category's yaw; None when no
        quarter turn fits a category that is not round within split_misfit (the blob is then
        read upright)."""
        ppm = frame.pixels_per_metre
        best = None
        for k, m in enumerate(self._upright_patches(comp, seg, angle)):
            upright = _turned_component(comp, m)
            sizes, misfit = self.turned_sizes((m.shape[1], m.shape[0]), ppm)
            s = self._scores(upright, misfit)
            c = int(np.argmax(s))
            # Only a reading that fits a category's size well, and one whose turn means something:
            # a blob of touching objects can look turned too, and is read upright as before.
            fits = misfit[c] <= self.split_misfit and self.domain.symmetry(self.domain.categories[c]) != "full"
            if fits and (best is None or s[c] > best[0]):
                best = (float(s[c]), k, c, _confidence(s, misfit, c), sizes[c])
        if best is None or best[3] < self.min_confidence:
            return None
        _, k, c, conf, (width, height) = best
        category = self.domain.categories[c]
        # The blob's width axis lies at -angle on the table (v runs down); the quarter turn k
        # that made it upright was counter-clockwise, so the object's own yaw is -angle - k pi/2.
        yaw = -angle - k * math.pi / 2.0
        if self.domain.symmetry(category) == "none":
            centre, wh, yaw = _handle_heading(comp.piece)
            width, height = self.turned_sizes(wh, ppm)[0][c]
        x, y = frame.to_metres(float(centre[0]), float(centre[1]))
        return SceneObject(category, float(width), float(height), x, y,
                           confidence=conf, yaw=float(fold_yaw(yaw, self.domain.symmetry(category))))

    def _read_upright(self, comp: Component, seg: Segmentation, frame: PixelFrame) -> SceneObject | None:
        """Returns the object of a blob the turned reading left (None when it is no object).

        Two boxes are read: its upright box, and its smallest box when that is turned at all
        (a knife two degrees off is as wide upright as a fork; a mouse turned by half a quarter
        fills its upright box as well as its own, so no area gain tells it is turned). Each is
        classified as the blob lies, a half turn away, and a quarter turn either way for the
        categories a quarter turn changes (a dessert spoon across the top of the plate, a knife
        on its side, a cup with its handle up): the best score wins, the upright box on a tie.
        A cup or mug then gets its heading (_headed); a round object keeps its upright box."""
        ppm, e = frame.pixels_per_metre, self.edge_px
        u0, v0, u1, v1 = comp.box
        boxes = [(np.array([(u0 + u1) / 2, (v0 + v1) / 2]), np.array([u1 - u0, v1 - v0], float), 0.0)]
        readings = [[(0, comp)]]  # per box: (quarter turn k, the component as classified)
        if comp.piece is not None and self._turnable_categories:
            readings[0] += [(k, _turned_component(comp, np.rot90(comp.piece.mask, k))) for k in (1, 2, 3)]
            centre, ext, angle = self._box_of(comp.piece)
            # Along its smallest box if that box is smaller or long (a fork's, measured on its
            # pixels' axis, may be neither smaller nor square): never a round thing's any-angle box.
            if abs(angle) >= SLIGHT_MIN and (ext.prod() < (u1 - u0) * (v1 - v0) or ext.max() >= 1.3 * ext.min()):
                # Its pixels turned back by the box's angle: the shape features of a thin object
                # change with the slightest turn (a knife 3 degrees off fills two thirds of its box).
                patches = self._upright_patches(comp, seg, angle)
                if patches:
                    boxes.append((centre, ext, angle))
                    readings.append([(k, _turned_component(comp, m)) for k, m in enumerate(patches)])
        best = None
        for b, (_, ext, _) in enumerate(boxes):
            for k, turned in readings[b]:
                along = ext[::-1] if k % 2 else ext  # the box along the object's own width and length
                if b == 0:  # the upright box, less the blur's widening: one size for every category
                    size = np.maximum(along - 2 * e, 1.0) / ppm
                    sizes, misfit = np.broadcast_to(size, self.edge_turned_own.shape), self._size_misfit(size)[0]
                else:  # along the turned box: each category's own widening off its own axes
                    sizes, misfit = self.turned_sizes(along, ppm)
                s = self._scores(turned, misfit)
                cats = self._turnable_categories if k else range(len(s))
                c = max(cats, key=lambda i: s[i])
                if k % 2 and misfit[c] > self.split_misfit:
                    continue  # a quarter turn only for a category it fits well
                if best is None or s[c] > best[0]:
                    best = (float(s[c]), b, k, c, misfit, s, sizes[c])
        _, b, k, c, misfit, s, (width, height) = best
        if misfit[c] > self.max_misfit:
            return None
        conf = _confidence(s, misfit, c)
        if conf < self.min_confidence:
            return None
        category = self.domain.categories[c]
        symmetry = self.domain.symmetry(category)
        if symmetry == "none":
            obj = frame.box_to_object(category, u0 + e, v0 + e, u1 - e, v1 - e, confidence=conf)
            return self._headed(obj, comp, seg, frame)
        if symmetry == "full" or (b == 0 and k % 2 == 0):
            return frame.box_to_object(category, u0 + e, v0 + e, u1 - e, v1 - e, confidence=conf)
        centre, _, angle = boxes[b]
        x, y = frame.to_metres(float(centre[0]), float(centre[1]))
        # As in _detect_turned: the width axis lies at -angle on the table (v runs down), and the
        # quarter turn k that made the blob upright was counter-clockwise.
        yaw = fold_yaw(-angle - k * math.pi / 2.0, symmetry)
        return SceneObject(category, float(width), float(height), x, y, confidence=conf, yaw=float(yaw))

    def features_at(self, comp: Component, seg: Segmentation, yaw: float) -> np.ndarray:
        """Returns the shape/colour features of a blob as the classifier reads it when it reads it
        right, for an object lying at `yaw` (table radians): its pixels turned upright, by the
        quarter turn nearest that yaw when it is within SLIGHT_MIN of one, else by its smallest
        box's angle and the quarter turn that brings the object's own axes upright
        (lvdiffusor.jobs.fit_prototypes fits the prototypes on these)."""
        quarter = round(yaw / (math.pi / 2))
        if comp.piece is None:
            return comp.features
        if abs(yaw - quarter * math.pi / 2) < SLIGHT_MIN:
            return _turned_component(comp, np.rot90(comp.piece.mask, -quarter % 4)).features
        angle = self._box_of(comp.piece)[2]
        patches = self._upright_patches(comp, seg, angle)
        if not patches:
            return comp.features
        k = min(range(4), key=lambda j: float(angular_distance(-angle - j * math.pi / 2, yaw, "none")))
        return _turned_component(comp, patches[k]).features

    def _headed(self, obj: SceneObject, comp: Component, seg: Segmentation, frame: PixelFrame) -> SceneObject:
        """Returns an upright blob's object of symmetry none (a cup, a mug) with its heading, the
        direction of its handle: turned by it where it is turn_min_deg or more from the image
        axes (its centre and extents then measured along it); else its box as it is, at the
        quarter turn nearest the heading (its own width and height swapped at an odd one)."""
        centre, (w, h), yaw = _handle_heading(comp.piece)
        quarter = round(yaw / (math.pi / 2))
        if abs(yaw - quarter * math.pi / 2) >= self.turn_min:
            ppm, e = frame.pixels_per_metre, self.edge_turned_px
            x, y = frame.to_metres(float(centre[0]), float(centre[1]))
            return SceneObject(obj.category, max(w - 2 * e, 1.0) / ppm, max(h - 2 * e, 1.0) / ppm, x, y,
                               confidence=obj.confidence, yaw=float(fold_yaw(yaw, "none")))
        if quarter % 2:
            obj = replace(obj, width=obj.height, height=obj.width)
        return obj.turned(float(fold_yaw(quarter * math.pi / 2, "none"))) if quarter % 4 else obj

def _features(m: np.ndarray, gray: np.ndarray, saturation: np.ndarray, solid: np.ndarray) -> tuple[int, np.ndarray]:
    """Returns (area, FEATURES) of a blob's mask `m` over its box's gray, saturation and solid
    (foreground before hole filling) pixels."""
    g = gray[m]
    sat = saturation[m]
    area = len(g)
    k90 = int(0.9 * (area - 1))
    p90 = float(np.partition(g, k90)[k90]) + 1e-3
    # The fractions of a boolean mask are counts over sizes: what .mean() computes
    # (an exact float64 count divided once), without its float pass.
    count = np.count_nonzero
    colour = [float(g.mean()), count(g < 0.75 * p90) / area, float(sat.mean()), count(solid & m) / area]
    return area, np.concatenate([_shape_features(m), colour])


def _shape_features(m: np.ndarray) -> np.ndarray:
    """Returns the shape features of a mask (FEATURES' first five): its fill of its box and the
    fills of the box's four border bands (a quarter of its height or width each)."""
    h, w = m.shape
    qh, qw = max(h // 4, 1), max(w // 4, 1)
    count = np.count_nonzero
    return np.array([count(m) / m.size, count(m[:qh]) / (qh * w), count(m[-qh:]) / (qh * w),
                     count(m[:, :qw]) / (h * qw), count(m[:, -qw:]) / (h * qw)])


def _turned_component(comp: Component, mask: np.ndarray) -> Component:
    """Returns the component of a blob as classified turned: `mask`, its mask turned (a quarter
    turn, or back upright), gives the box and the shape features; the colour features are the
    blob's own (a turn moves its pixels, not their colours)."""
    shape = _shape_features(mask)
    return Component((0, 0, mask.shape[1], mask.shape[0]), comp.area,
                     np.concatenate([shape, comp.features[len(shape):]]), comp.piece)


SLIGHT_MIN = math.radians(0.5)  # a smallest box turned by less reads as its upright box
ENCLOSED = 0.95  # a colour piece this much within another's outline lies inside it (_absorb_enclosed)


def _piece_arrays(piece: Piece, seg: Segmentation, gray: np.ndarray) -> tuple[np.ndarray, ...]:
    """Returns a piece's (mask, gray, saturation, solid) over its box: what _features reads."""
    h, w = piece.mask.shape
    window = (slice(piece.v0, piece.v0 + h), slice(piece.u0, piece.u0 + w))
    return piece.mask, gray[window], seg.saturation[window], seg.solid[window]


def _confidence(scores: np.ndarray, misfit: np.ndarray, c: int) -> float:
    """Returns the confidence of category c: its share of the softmax of the scores, times a
    decay with its size misfit."""
    p = np.exp(scores - scores.max())
    return float(p[c] / p.sum()) * float(np.exp(-misfit[c] / 0.2))


def _smallest_box(piece: Piece) -> tuple[np.ndarray, np.ndarray, float]:
    """Returns the oriented box of a piece (image pixels: u right, v down): centre, extents
    along and across its angle, and the angle in (-pi/4, pi/4].

    The angle is min_area_rect's, of the corners of the piece's boundary pixels, for a blob
    that fills that rectangle (a box-like object); for one that fills it less than an ellipse
    fills its box and a bit (an ellipse, a spoon's bowl on its handle), the axis of its pixels'
    second moments, which the outline's bumps do not tilt; the extents are then measured
    along that axis."""
    m = piece.mask
    # The hull of the pixels' squares is the hull of each row's end squares: their corners.
    rows = np.flatnonzero(m.any(axis=1))
    left = m[rows].argmax(axis=1)
    right = m.shape[1] - m[rows, ::-1].argmax(axis=1)
    corners = np.concatenate([np.stack([u, rows + dv], axis=1) for u in (left, right) for dv in (0, 1)]).astype(np.float64)
    centre, ext, angle = min_area_rect(corners)
    if np.count_nonzero(m) >= ROUNDISH_FILL * ext[0] * ext[1]:
        return centre + (piece.u0, piece.v0), ext, angle
    vv, uu = np.nonzero(m)
    cov = np.cov(np.stack([uu, vv]).astype(np.float64))
    evals, evecs = np.linalg.eigh(cov)
    major = math.atan2(evecs[1, 1], evecs[0, 1])
    angle = (major + math.pi / 4) % (math.pi / 2) - math.pi / 4
    if angle <= -math.pi / 4:
        angle += math.pi / 2
    a = np.array([math.cos(angle), math.sin(angle)])
    b = np.array([-a[1], a[0]])
    pa, pb = corners @ a, corners @ b
    centre = a * (pa.max() + pa.min()) / 2 + b * (pb.max() + pb.min()) / 2
    return centre + (piece.u0, piece.v0), np.array([np.ptp(pa), np.ptp(pb)]), angle


ROUNDISH_FILL = 0.82  # an ellipse fills pi/4 = 0.785 of its box


def _box_gap(a: Piece, b: Piece) -> float:
    """Returns the distance (pixels) between two pieces' boxes (0 where they touch or overlap)."""
    au0, av0, au1, av1 = a.box
    bu0, bv0, bu1, bv1 = b.box
    du = max(bu0 - au1, au0 - bu1, 0)
    dv = max(bv0 - av1, av0 - bv1, 0)
    return math.hypot(du, dv)


# Pixels farther than this beyond the body's inscribed circle are the handle (chosen on prompts seed
# 31337, 65 and 82 isolated mugs of office_vanilla and office_lefthanded: 0.5, 1.5 and 3 px gave
# median yaw errors of 1.49 (ol), 1.03 / 0.76 and 1.23 / 0.79 degrees).
HANDLE_MARGIN_PX = 1.5


def _handle_heading(piece: Piece) -> tuple[np.ndarray, np.ndarray, float]:
    """Returns the box centre (image pixels), extents and the table yaw of a round body with a handle (a
    cup, a mug): the body is the piece's largest inscribed circle (the maximum of its distance
    transform; its centre the middle of that maximum's pixels), the handle the pixels more than
    HANDLE_MARGIN_PX outside it on the side of the pixel farthest from that centre (within 60
    degrees of it: a shadow's crescent on the other side is not the handle), and the width axis
    points from the body's centre to the handle's centroid (to the farthest pixel where fewer than
    3 pixels are the handle); the centre is the middle of the pixels' extents along and across that
    axis, and its extents there (pixels).

    The handle's centroid averages over its pixels; the single farthest pixel from the pixels'
    centroid, which the axis pointed to before, moved with the outline's pixel steps (median error
    2.4-3.6 degrees on the mugs above, under 1 now)."""
    m = piece.mask
    v, u = np.nonzero(m)
    pts = np.stack([u + 0.5, v + 0.5], axis=1).astype(np.float64)
    # holes filled: a pixel of noise inside the body would shrink its inscribed circle
    depth = ndimage.distance_transform_edt(np.pad(fill_holes(m), 1))[1:-1, 1:-1]
    radius = float(depth.max())
    cv, cu = np.nonzero(depth >= radius - 0.5)
    d = pts - np.array([cu.mean() + 0.5, cv.mean() + 0.5])
    dist2 = (d * d).sum(axis=1)
    tip = d[np.argmax(dist2)]  # the handle's far end: farther out than any shadow or bump of the body
    # its pixels: outside the body, and on the tip's side of it (within 60 degrees)
    handle = (dist2 > (radius + HANDLE_MARGIN_PX) ** 2) & (d @ tip > 0.5 * np.sqrt(dist2) * np.hypot(*tip))
    if np.count_nonzero(handle) >= 3:
        tip = d[handle].mean(axis=0)
    a = tip / max(float(np.hypot(*tip)), 1e-9)
    b = np.array([-a[1], a[0]])
    pa, pb = pts @ a, pts @ b
    centre = a * (pa.max() + pa.min()) / 2 + b * (pb.max() + pb.min()) / 2
    extents = np.array([np.ptp(pa), np.ptp(pb)]) + 1.0  # pixel centres: one pixel more edge to edge
    return centre + (piece.u0, piece.v0), extents, math.atan2(-a[1], a[0])  # v runs down: the table's y is -v


def load_prototypes(path: str | Path | None = None) -> dict:
    """Returns the fitted prototypes (default: the packaged pixel_prototypes.json)."""
    path = Path(path) if path else PROTOTYPES_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DetectorError(f"{path}: pixel prototypes not found; "
                            "fit them with `python -m lvdiffusor.jobs.fit_prototypes`") from None
    except json.JSONDecodeError as err:
        raise DetectorError(f"{path}: not valid JSON: {err}") from None
