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
   merged when together they fit better; cuts are judged after that merge.
4. Classification: the size in metres against the vocabulary's size ranges (a strong cue),
   plus shape and colour features (fill ratio, fill of the four border bands, brightness,
   dark fraction, saturation, solidity) scored against per-category prototypes (mean and
   spread) fitted on rendered scenes whose seeds are disjoint from the tests'
   (pixel_prototypes.json, written by `python -m lvdiffusor.jobs.fit_prototypes`).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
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
from lvdiffusor.scene import PixelFrame, SceneObject

PROTOTYPES_FILE = Path(__file__).with_name("pixel_prototypes.json")
FEATURES = ("fill", "top", "bottom", "left", "right", "gray", "dark", "saturation", "solid")


@dataclass(frozen=True)
class Component:
    """One segmented blob: its pixel box (u0, v0, u1, v1 exclusive) and its features."""

    box: tuple[int, int, int, int]
    area: int
    features: np.ndarray  # in FEATURES order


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
        self.mean = np.array([table[c]["mean"] for c in domain.categories], dtype=np.float64)
        self.std = np.array([table[c]["std"] for c in domain.categories], dtype=np.float64)
        self._log_ranges = log_size_ranges(domain)  # size_misfit's, computed once
        self._grids: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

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
            colours = (2, 3) if self._atypical(comp) or self._may_carry(blob, ppm) else ()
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
        return [comps.get(p.sources) or self._component(p, seg, gray) for p in merged_now]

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
        sizes = np.array([top.box[2:], base.box[2:]], float) - np.array([top.box[:2], base.box[:2]], float)
        misfit = self._size_misfit((sizes - 2 * self.edge_px) / ppm)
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
        return self._boxes_misfit([p.box for p in merged if ids & set(p.sources)], width_px)

    def _boxes_misfit(self, boxes: list[tuple[int, int, int, int]], width_px: int) -> float:
        """Returns the worst over pixel boxes of each box's best size misfit over the
        vocabulary (0 for no box), all boxes scored in one array."""
        if not boxes:
            return 0.0
        ppm = width_px / self.domain.ws.width
        b = np.array(boxes, dtype=float)
        size = (b[:, 2:] - b[:, :2] - 2 * self.edge_px) / ppm
        return float(self._size_misfit(size).min(axis=1).max())

    def _merge_fragments(self, pieces: list[Piece], ppm: float) -> list[Piece]:
        """Returns the pieces with those of one object drawn apart joined: stacked in a
        column, a few pixels apart, and together of a size that fits the vocabulary better
        than either alone."""
        n = len(pieces)
        if n < 2:
            return pieces
        boxes = np.array([p.box for p in pieces], dtype=float)
        mis = self._size_misfit((boxes[:, 2:] - boxes[:, :2]) / ppm).min(axis=1)
        gap = self.gap_m * ppm
        # The pairs (a, b) to consider, as (n, n) arrays, a the row: b starts just below a
        # and the two overlap enough in u. np.nonzero lists them in the (a, b) loop order.
        u0, v0, u1, v1 = boxes.T
        below = (v1[:, None] <= v0[None, :] + 1) & (v0[None, :] - v1[:, None] <= gap)
        overlap = np.minimum(u1[:, None], u1[None, :]) - np.maximum(u0[:, None], u0[None, :])
        width = u1 - u0
        wide = ~(overlap < 0.6 * np.minimum(width[:, None], width[None, :]))
        np.fill_diagonal(below, False)
        pa, pb = np.nonzero(below & wide)
        group = list(range(n))
        if len(pa):
            union = np.stack([np.maximum(u1[pa], u1[pb]) - np.minimum(u0[pa], u0[pb]), v1[pb] - v0[pa]], axis=1) / ppm
            better = self._size_misfit(union).min(axis=1) < np.minimum(mis[pa], mis[pb])
            for a, b in zip(pa[better].tolist(), pb[better].tolist()):
                ga, gb = group[a], group[b]
                group = [ga if g == gb else g for g in group]
        out = []
        for g in dict.fromkeys(group):
            members = [pieces[i] for i in range(n) if group[i] == g]
            out.append(members[0] if len(members) == 1 else Piece.union(members))
        return out

    def _component(self, piece: Piece, seg: Segmentation, gray: np.ndarray) -> Component:
        m = piece.mask
        h, w = m.shape
        qh, qw = max(h // 4, 1), max(w // 4, 1)
        v0, u0 = piece.v0, piece.u0
        g = gray[v0 : v0 + h, u0 : u0 + w][m]
        sat = seg.saturation[v0 : v0 + h, u0 : u0 + w][m]
        area = len(g)
        k90 = int(0.9 * (area - 1))
        p90 = float(np.partition(g, k90)[k90]) + 1e-3
        # The fractions of a boolean mask are counts over sizes: what .mean() computes
        # (an exact float64 count divided once), without its float pass.
        count = np.count_nonzero
        feats = np.array(
            [
                area / m.size,
                count(m[:qh]) / (qh * w),
                count(m[-qh:]) / (qh * w),
                count(m[:, :qw]) / (h * qw),
                count(m[:, -qw:]) / (h * qw),
                float(g.mean()),
                count(g < 0.75 * p90) / area,
                float(sat.mean()),
                count(seg.solid[v0 : v0 + h, u0 : u0 + w] & m) / area,
            ]
        )
        return Component(piece.box, area, feats)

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
            fit = self._boxes_misfit([p.box for p in parts], seg.labels.shape[1])
            if fit < best_fit:
                best, best_fit = parts, fit
                if fit == 0.0:
                    break  # a perfect fit (misfits are >= 0): no later cut can beat it
        return best

    def _atypical(self, comp: Component) -> bool:
        """Returns whether a blob looks like no category (a likely merge of two objects)."""
        z2 = (((comp.features[None, :] - self.mean) / self.std) ** 2).mean(axis=1)
        return bool(z2.min() > self.atypical)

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
            # Each piece cropped to its label's box: what Piece.crop(lab == i) gives.
            sizes = np.bincount(lab.ravel(), minlength=n + 1)
            for i, sl in enumerate(ndimage.find_objects(lab), start=1):
                if sizes[i] >= min_area:
                    pieces.append(Piece(blob.v0 + sl[0].start, blob.u0 + sl[1].start, lab[sl] == i))
        return pieces if len(pieces) >= 2 else []

    # --- classification ---------------------------------------------------------------------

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

    def classify(self, comp: Component, ppm: float) -> tuple[str, float] | None:
        """Returns (category, confidence) of a component, or None when it is no object."""
        misfit = self.misfit(comp, ppm)
        s = self._scores(comp, misfit)  # the misfit once, not again inside scores()
        best = int(np.argmax(s))
        if misfit[best] > self.max_misfit:
            return None
        p = np.exp(s - s.max())
        confidence = float(p[best] / p.sum()) * float(np.exp(-misfit[best] / 0.2))
        return self.domain.categories[best], confidence

    def detect(self, image: Image.Image) -> list[SceneObject]:
        """Returns the objects found in the image (metres, table frame), best confidence first."""
        frame = PixelFrame.for_image(self.domain.ws, image.width)
        ppm = frame.pixels_per_metre
        out = []
        for comp in self.components(self.segment(image)):
            found = self.classify(comp, ppm)
            if found is None or found[1] < self.min_confidence:
                continue
            u0, v0, u1, v1 = comp.box
            e = self.edge_px
            out.append(frame.box_to_object(found[0], u0 + e, v0 + e, u1 - e, v1 - e, confidence=found[1]))
        return sorted(out, key=lambda o: -o.confidence)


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
