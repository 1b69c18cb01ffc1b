"""Padded batches of scenes with different numbers of objects, and the checks on their input.

A batch of S scenes is held as tensors padded to N objects, with a mask saying which slots are
real. Positions and sizes are normalised by the workspace half-extent, so a layout lies in
[-1, 1]^2 per object. Scenes are checked here, at the edge of the model: an unknown category,
a missing or non-finite value, an empty scene or too many objects raise SceneInputError naming
the scene, the object and the field, and so does an object larger than the workspace.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene


class SceneInputError(LvdError, ValueError):
    """A scene cannot be given to the model; the message names the scene and the field."""


@dataclass(frozen=True)
class PaddedScenes:
    """S scenes padded to N objects: x, sizes (S, N, 2) normalised; categories (S, N); mask (S, N)."""

    x: torch.Tensor
    sizes: torch.Tensor
    categories: torch.Tensor
    mask: torch.Tensor
    counts: np.ndarray  # (S,) objects per scene, on the host so that batching never syncs

    def __len__(self) -> int:
        return int(self.counts.shape[0])

    def to(self, device: torch.device | str) -> PaddedScenes:
        return replace(
            self,
            x=self.x.to(device),
            sizes=self.sizes.to(device),
            categories=self.categories.to(device),
            mask=self.mask.to(device),
        )

    def take(self, index: np.ndarray) -> PaddedScenes:
        """Returns the scenes at `index` (host integers), padded to their own largest count."""
        n = int(self.counts[index].max())
        idx = torch.from_numpy(np.ascontiguousarray(index)).to(self.x.device)
        return PaddedScenes(
            self.x.index_select(0, idx)[:, :n],
            self.sizes.index_select(0, idx)[:, :n],
            self.categories.index_select(0, idx)[:, :n],
            self.mask.index_select(0, idx)[:, :n],
            self.counts[index],
        )

    def repeat(self, k: int) -> PaddedScenes:
        """Returns each scene repeated k times in a row (scene 0 k times, then scene 1, ...)."""
        return PaddedScenes(
            self.x.repeat_interleave(k, 0),
            self.sizes.repeat_interleave(k, 0),
            self.categories.repeat_interleave(k, 0),
            self.mask.repeat_interleave(k, 0),
            np.repeat(self.counts, k),
        )


def check_scene(scene: Scene, vocabulary: Sequence[str], max_objects: int, require_positions: bool,
                workspace: Sequence[float] | None = None) -> None:
    """Raises SceneInputError naming the scene and field of the first thing the model cannot take.

    With the workspace's (width, height), an object wider or deeper than it is refused: no
    goal could hold it inside (DESIGN.md section 5), and clipping would hide that.
    """
    if not scene.objects:
        raise SceneInputError(f"scene {scene.id}: objects: the scene is empty")
    if len(scene.objects) > max_objects:
        raise SceneInputError(
            f"scene {scene.id}: objects: {len(scene.objects)} objects, the model takes at most {max_objects}"
        )
    known = set(vocabulary)
    for i, obj in enumerate(scene.objects):
        if obj.category not in known:
            raise SceneInputError(
                f"scene {scene.id}: object {i}: category {obj.category!r} is not in the vocabulary "
                f"({', '.join(vocabulary)})"
            )
        for name in ("width", "height"):
            v = getattr(obj, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise SceneInputError(f"scene {scene.id}: object {i}: {name} must be a positive finite number, got {v!r}")
        if workspace is not None and (obj.width > workspace[0] or obj.height > workspace[1]):
            raise SceneInputError(
                f"scene {scene.id}: object {i}: the {obj.category} of {obj.width:g} m x {obj.height:g} m does not "
                f"fit the {workspace[0]:g} m x {workspace[1]:g} m workspace"
            )
        if require_positions:
            for name in ("x", "y"):
                if not math.isfinite(getattr(obj, name)):
                    raise SceneInputError(f"scene {scene.id}: object {i}: {name} is not finite")


def pad_scenes(scenes: Sequence[Scene], vocabulary: Sequence[str], half_extent: Sequence[float],
               max_objects: int, require_positions: bool = False) -> PaddedScenes:
    """Returns the scenes checked and padded to their largest object count (CPU tensors).

    Missing positions (NaN, allowed unless `require_positions`) become 0; the model never reads
    them when sampling, only when training.
    """
    if not scenes:
        raise SceneInputError("no scenes given")
    index = {c: k for k, c in enumerate(vocabulary)}
    extent = [2.0 * float(h) for h in half_extent]
    for scene in scenes:
        check_scene(scene, vocabulary, max_objects, require_positions, extent)
    counts = np.array([len(s.objects) for s in scenes], dtype=np.int64)
    n = int(counts.max())
    scale = np.asarray(half_extent, dtype=np.float64)
    x = np.zeros((len(scenes), n, 2), dtype=np.float32)
    sizes = np.zeros((len(scenes), n, 2), dtype=np.float32)
    cats = np.zeros((len(scenes), n), dtype=np.int64)
    mask = np.zeros((len(scenes), n), dtype=bool)
    for s, scene in enumerate(scenes):
        k = counts[s]
        pos = np.nan_to_num(scene.positions(), nan=0.0)
        x[s, :k] = pos / scale
        # The model places positions only (orientation part 2 is to come): it places each object's
        # footprint, the axis-aligned box around it as turned, so that its guidance keeps turned
        # boxes apart too. At yaw 0 (and a half turn) that is the object's own box.
        sizes[s, :k] = scene.footprints() / scale
        cats[s, :k] = [index[c] for c in scene.categories]
        mask[s, :k] = True
    return PaddedScenes(torch.from_numpy(x), torch.from_numpy(sizes), torch.from_numpy(cats),
                        torch.from_numpy(mask), counts)
