"""Padded batches of scenes with different numbers of objects, and the checks on their input.

A batch of S scenes is held as tensors padded to N objects, with a mask saying which slots are
real. Positions and sizes are normalised by the workspace half-extent, so a layout lies in
[-1, 1]^2 per object. A model with an orientation (model.orientation, lvdiffusor.diffusion.pose)
holds each object's yaw in the state after its position, as that orientation writes it, and
takes the object's own extents as its size; a position-only model takes its footprint.

Scenes are checked here, at the edge of the model: an unknown category, a missing or non-finite
value, an empty scene or too many objects raise SceneInputError naming the scene, the object and
the field, and so does an object larger than the workspace.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from lvdiffusor.diffusion.pose import state_dims, yaw_state
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene


class SceneInputError(LvdError, ValueError):
    """A scene cannot be given to the model; the message names the scene and the field."""


@dataclass(frozen=True)
class PaddedScenes:
    """S scenes padded to N objects: x (S, N, D) the state (2 of position, then the yaw's own),
    sizes (S, N, 2) normalised; categories, mask, and each object's symmetry order (S, N)."""

    x: torch.Tensor
    sizes: torch.Tensor
    categories: torch.Tensor
    mask: torch.Tensor
    counts: np.ndarray  # (S,) objects per scene, on the host so that batching never syncs
    orders: torch.Tensor  # (S, N) int64: lvdiffusor.diffusion.pose.ORDERS of each object (0: round)
    # A joint model's condition of each scene (lvdiffusor.functions): its function's token rows
    # (S, P) long and its workspace's width and height in metres (S, 2); None for a per-domain model.
    tokens: torch.Tensor | None = None
    workspace: torch.Tensor | None = None
    # (S,) bool: the scenes whose function mirrors the frame (a left hand, under joint.hand
    # reflection or both: lvdiffusor.diffusion.joint); None where no function does
    mirror: torch.Tensor | None = None

    @property
    def function(self) -> tuple[torch.Tensor, ...] | None:
        """Returns what the score network reads of the scenes' functions: (tokens, workspace), and the
        mirror flags where there are any (None: a per-domain model's)."""
        if self.tokens is None:
            return None
        return (self.tokens, self.workspace) if self.mirror is None else (self.tokens, self.workspace, self.mirror)

    def with_function(self, tokens: Sequence[Sequence[int]], workspace: Sequence[Sequence[float]],
                      mirror: Sequence[bool] | None = None) -> PaddedScenes:
        """Returns the scenes with each one's function rows, workspace and mirror flag (one per scene)."""
        tok = torch.as_tensor(np.asarray(tokens, dtype=np.int64).reshape(len(self), -1), device=self.x.device)
        ws = torch.as_tensor(np.asarray(workspace, dtype=np.float32).reshape(len(self), 2), device=self.x.device)
        flip = None if mirror is None else torch.as_tensor(np.asarray(mirror, dtype=bool).reshape(len(self)),
                                                           device=self.x.device)
        return replace(self, tokens=tok, workspace=ws, mirror=flip)

    def state_mask(self) -> torch.Tensor:
        """Returns the (S, N, D) float mask of the state's live coordinates: the positions of the
        real objects, and their yaw coordinates unless they are round (order 0)."""
        live = self.mask[..., None].to(self.x.dtype)
        if self.x.shape[-1] == 2:
            return live.expand(self.x.shape)
        turns = (self.orders > 0)[..., None].to(self.x.dtype).expand(*self.orders.shape, self.x.shape[-1] - 2)
        return torch.cat([live.expand(*self.mask.shape, 2), live * turns], dim=-1)

    def __len__(self) -> int:
        return int(self.counts.shape[0])

    def to(self, device: torch.device | str) -> PaddedScenes:
        return replace(
            self,
            x=self.x.to(device),
            sizes=self.sizes.to(device),
            categories=self.categories.to(device),
            mask=self.mask.to(device),
            orders=self.orders.to(device),
            tokens=None if self.tokens is None else self.tokens.to(device),
            workspace=None if self.workspace is None else self.workspace.to(device),
            mirror=None if self.mirror is None else self.mirror.to(device),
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
            self.orders.index_select(0, idx)[:, :n],
            None if self.tokens is None else self.tokens.index_select(0, idx),
            None if self.workspace is None else self.workspace.index_select(0, idx),
            None if self.mirror is None else self.mirror.index_select(0, idx),
        )

    def repeat(self, k: int) -> PaddedScenes:
        """Returns each scene repeated k times in a row (scene 0 k times, then scene 1, ...)."""
        return PaddedScenes(
            self.x.repeat_interleave(k, 0),
            self.sizes.repeat_interleave(k, 0),
            self.categories.repeat_interleave(k, 0),
            self.mask.repeat_interleave(k, 0),
            np.repeat(self.counts, k),
            self.orders.repeat_interleave(k, 0),
            None if self.tokens is None else self.tokens.repeat_interleave(k, 0),
            None if self.workspace is None else self.workspace.repeat_interleave(k, 0),
            None if self.mirror is None else self.mirror.repeat_interleave(k, 0),
        )

    def slice(self, start: int, stop: int) -> PaddedScenes:
        """Returns scenes start..stop-1, padded as they are (a chunk of a batch)."""
        return PaddedScenes(
            self.x[start:stop], self.sizes[start:stop], self.categories[start:stop], self.mask[start:stop],
            self.counts[start:stop], self.orders[start:stop],
            None if self.tokens is None else self.tokens[start:stop],
            None if self.workspace is None else self.workspace[start:stop],
            None if self.mirror is None else self.mirror[start:stop],
        )


def concat_padded(parts: Sequence[PaddedScenes]) -> PaddedScenes:
    """Returns the scenes of several padded sets, in order, padded to the largest object count:
    a joint model's batch of scenes of several domains, each normalised by its own workspace."""
    if not parts:
        raise SceneInputError("no scenes given")
    if len(parts) == 1:
        return parts[0]
    n = max(int(p.x.shape[1]) for p in parts)

    def cat(name: str) -> torch.Tensor:
        out = []
        for p in parts:
            v = getattr(p, name)
            out.append(torch.nn.functional.pad(v, (0, 0, 0, n - v.shape[1]) if v.dim() == 3 else (0, n - v.shape[1])))
        return torch.cat(out)

    conditioned = {p.tokens is None for p in parts}
    if len(conditioned) != 1:
        raise ValueError("scenes with a function and scenes without one cannot share a batch")
    flips = {p.mirror is None for p in parts}
    if len(flips) != 1:
        raise ValueError("scenes with mirror flags and scenes without cannot share a batch")
    return PaddedScenes(
        cat("x"), cat("sizes"), cat("categories"), cat("mask"),
        np.concatenate([p.counts for p in parts]), cat("orders"),
        None if parts[0].tokens is None else torch.cat([p.tokens for p in parts]),
        None if parts[0].workspace is None else torch.cat([p.workspace for p in parts]),
        None if parts[0].mirror is None else torch.cat([p.mirror for p in parts]),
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
            for name in ("x", "y", "yaw"):
                if not math.isfinite(getattr(obj, name)):
                    raise SceneInputError(f"scene {scene.id}: object {i}: {name} is not finite")


def pad_scenes(scenes: Sequence[Scene], vocabulary: Sequence[str], half_extent: Sequence[float],
               max_objects: int, require_positions: bool = False, *, orientation: str,
               orders: Sequence[int]) -> PaddedScenes:
    """Returns the scenes checked and padded to their largest object count (CPU tensors).

    `orientation` is the model's (model.orientation); `orders` the symmetry order of each
    category of the vocabulary (lvdiffusor.diffusion.pose.symmetry_orders). Missing positions (NaN,
    allowed unless `require_positions`) become 0; the model never reads them when sampling, only
    when training, and the same holds of the yaw.
    """
    dims = state_dims(orientation)
    if len(orders) != len(vocabulary):
        raise ValueError(f"{len(orders)} symmetry orders for a vocabulary of {len(vocabulary)} categories")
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
    yaw = np.zeros((len(scenes), n), dtype=np.float64)
    sizes = np.zeros((len(scenes), n, 2), dtype=np.float32)
    cats = np.zeros((len(scenes), n), dtype=np.int64)
    mask = np.zeros((len(scenes), n), dtype=bool)
    for s, scene in enumerate(scenes):
        k = counts[s]
        pos = np.nan_to_num(scene.positions(), nan=0.0)
        x[s, :k] = pos / scale
        if dims == 2:
            # A position-only model places each object's footprint, the axis-aligned box around
            # it as turned, so that its guidance keeps turned boxes apart too. At yaw 0 (and a
            # half turn) that is the object's own box.
            sizes[s, :k] = scene.footprints() / scale
        else:
            sizes[s, :k] = scene.sizes() / scale
            yaw[s, :k] = np.nan_to_num(scene.yaws(), nan=0.0)
        cats[s, :k] = [index[c] for c in scene.categories]
        mask[s, :k] = True
    cat_t = torch.from_numpy(cats)
    order_t = torch.as_tensor(list(orders), dtype=torch.int64)[cat_t] * torch.from_numpy(mask)
    state = torch.from_numpy(x)
    if dims > 2:
        turn = yaw_state(torch.from_numpy(yaw), order_t, orientation).to(torch.float32)
        state = torch.cat([state, turn * torch.from_numpy(mask)[..., None]], dim=-1)
    return PaddedScenes(state, torch.from_numpy(sizes), cat_t, torch.from_numpy(mask), counts, order_t)
