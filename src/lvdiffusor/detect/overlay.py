"""Overlay figure: detected boxes and labels (and the truth, when known) drawn on a few images."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from PIL import Image, ImageDraw, ImageFont

from lvdiffusor.domains import Domain
from lvdiffusor.geometry import corners
from lvdiffusor.scene import PixelFrame, SceneObject


@dataclass
class OverlayPanel:
    """One scene of the figure: its image, what was detected, and (optionally) the truth."""

    image: Image.Image
    detections: Sequence[SceneObject]
    truth: Sequence[SceneObject] | None = None
    caption: str = ""


def _palette(n: int) -> list[tuple[int, int, int]]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [tuple(int(255 * c) for c in cmap(i % 10)[:3]) for i in range(n)]


def draw_panel(panel: OverlayPanel, domain: Domain, scale: float = 2.0) -> Image.Image:
    """Returns the panel's image enlarged by `scale`, truth in white, detections coloured; a
    turned object's box is drawn turned (and a cup's or mug's heading as a line to its handle)."""
    frame = PixelFrame.for_image(domain.ws, panel.image.width)
    size = (round(panel.image.width * scale), round(panel.image.height * scale))
    canvas = panel.image.convert("RGB").resize(size, Image.Resampling.BILINEAR)
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default(size=max(10, round(6 * scale)))
    colours = dict(zip(domain.categories, _palette(len(domain.categories))))
    def outline(obj, colour, width: int) -> None:
        if obj.yaw == 0.0:
            u0, v0, u1, v1 = (c * scale for c in frame.object_to_box(obj))
            draw.rectangle((u0, v0, u1, v1), outline=colour, width=width)
            return
        pts = [tuple(c * scale for c in frame.to_pixels(x, y))
               for x, y in corners([[obj.x, obj.y]], [[obj.width, obj.height]], obj.yaw)[0]]
        draw.polygon(pts, outline=colour, width=width)
        if obj.category in domain.vocabulary and domain.symmetry(obj.category) == "none":
            tip = frame.to_pixels(obj.x + obj.width / 2 * math.cos(obj.yaw), obj.y + obj.width / 2 * math.sin(obj.yaw))
            mid = frame.to_pixels(obj.x, obj.y)
            draw.line([tuple(c * scale for c in mid), tuple(c * scale for c in tip)], fill=colour, width=width)

    for obj in panel.truth or ():
        outline(obj, (255, 255, 255), 1)
    for obj in panel.detections:
        u0, v0, _, _ = (c * scale for c in frame.object_to_box(obj))
        colour = colours.get(obj.category, (255, 0, 0))
        outline(obj, colour, 2)
        text = f"{obj.category} {obj.confidence:.2f}"
        box = draw.textbbox((u0 + 2, v0 + 1), text, font=font)
        draw.rectangle(box, fill=colour)
        draw.text((u0 + 2, v0 + 1), text, fill=(255, 255, 255), font=font)
    if panel.caption:
        box = draw.textbbox((4, size[1] - 4), panel.caption, font=font, anchor="ls")
        draw.rectangle(box, fill=(0, 0, 0))
        draw.text((4, size[1] - 4), panel.caption, fill=(255, 255, 255), font=font, anchor="ls")
    return canvas


def overlay_grid(
    panels: Sequence[OverlayPanel], domain: Domain, columns: int = 2, scale: float = 2.0, gap: int = 6
) -> Image.Image:
    """Returns one image with the panels in a grid (row-major), on a dark background."""
    if not panels:
        return Image.new("RGB", (64, 32), (30, 30, 30))
    tiles = [draw_panel(p, domain, scale) for p in panels]
    columns = max(1, min(columns, len(tiles)))
    rows = -(-len(tiles) // columns)
    w = max(t.width for t in tiles)
    h = max(t.height for t in tiles)
    grid = Image.new("RGB", (columns * w + (columns + 1) * gap, rows * h + (rows + 1) * gap), (30, 30, 30))
    for k, tile in enumerate(tiles):
        r, c = divmod(k, columns)
        grid.paste(tile, (gap + c * (w + gap), gap + r * (h + gap)))
    return grid
