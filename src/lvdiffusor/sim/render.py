"""Images of an episode: top-down before/after views (ER_TINY_RENDERER) with the goals drawn
over them, and the frames of a short GIF seen from over the user's shoulder.
"""

from __future__ import annotations

import io
import math
from typing import Sequence

import numpy as np
import pybullet as p
from PIL import Image, ImageDraw

from lvdiffusor.scene import PixelFrame
from lvdiffusor.sim.world import World


def top_down(world: World, width: int) -> tuple[Image.Image, PixelFrame]:
    """Returns a top-down image covering exactly the workspace (+y up) and its pixel frame."""
    ws = world.domain.ws
    frame = PixelFrame.for_image(ws, width)
    w, h = frame.size_px
    # A far camera with a narrow field of view is close to orthographic over the low objects.
    distance = 6.0
    fov = math.degrees(2 * math.atan(ws.height / 2 / distance))
    view = p.computeViewMatrix([0, 0, world.table_top + distance], [0, 0, world.table_top], [0, 1, 0])
    proj = p.computeProjectionMatrixFOV(fov, ws.width / ws.height, distance - 1.0, distance + 1.0)
    img = _render(world, w, h, view, proj)
    return img, frame


def oblique(world: World, width: int) -> Image.Image:
    """Returns a view of the table and the arm from above its far right corner."""
    ws = world.domain.ws
    h = int(width * 0.75)
    target = [0, -0.1, world.table_top]
    eye = [ws.width * 0.65 + 0.2, ws.height * 0.9 + 0.35, world.table_top + ws.width * 0.55 + 0.4]
    view = p.computeViewMatrix(eye, target, [0, 0, 1])
    proj = p.computeProjectionMatrixFOV(55, width / h, 0.1, 10.0)
    return _render(world, width, h, view, proj)


def _render(world: World, w: int, h: int, view, proj) -> Image.Image:
    _, _, rgba, _, _ = p.getCameraImage(w, h, view, proj, renderer=p.ER_TINY_RENDERER,
                                         physicsClientId=world.client)
    arr = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
    return Image.fromarray(arr)


def draw_goals(img: Image.Image, frame: PixelFrame, boxes: np.ndarray,
               ok: Sequence[bool] | None = None, arrows_from: np.ndarray | None = None,
               goals: np.ndarray | None = None) -> Image.Image:
    """Returns the image with the goal boxes outlined as turned (`boxes`: (N, 4, 2) corners, as
    lvdiffusor.geometry.corners gives them; green: reached, red: missed, white: to do), a tick from
    each centre to its width edge for the heading, and, when given, arrows from the initial
    centres to the goals."""
    out = img.copy()
    d = ImageDraw.Draw(out)
    for k, corners in enumerate(np.asarray(boxes, dtype=float)):
        colour = (255, 255, 255) if ok is None else ((40, 200, 60) if ok[k] else (230, 40, 40))
        d.polygon([frame.to_pixels(x, y) for x, y in corners], outline=colour, width=2)
        centre, edge = corners.mean(axis=0), (corners[1] + corners[2]) / 2.0
        d.line([frame.to_pixels(*centre), frame.to_pixels(*edge)], fill=colour, width=1)
    if arrows_from is not None and goals is not None:
        for (sx, sy), (gx, gy) in zip(arrows_from, goals):
            a, b = frame.to_pixels(sx, sy), frame.to_pixels(gx, gy)
            d.line([a, b], fill=(255, 230, 0), width=1)
            d.ellipse([b[0] - 2, b[1] - 2, b[0] + 2, b[1] + 2], fill=(255, 230, 0))
    return out


def gif_bytes(frames: Sequence[Image.Image], frame_seconds: float) -> bytes:
    """Returns an animated GIF of the frames, each shown `frame_seconds`."""
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=list(frames[1:]),
                   duration=max(int(frame_seconds * 1000), 20), loop=0)
    return buf.getvalue()
