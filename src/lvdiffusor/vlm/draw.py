"""Drawing a top-down, photo-like picture of a table: the procedural VLM's renderer.

The visual language (kept stable: the pixel detector is tuned against it). Every object fills
its own box: its silhouette touches all four sides, so the box of its pixels is its footprint
(a cup's box includes its handle). Upright (yaw 0), long objects (cutlery, pens) lie along y. A
turned object is drawn upright on a layer of its own and turned by its yaw about its centre
(premultiplied alpha, bicubic), its shadow the turned footprint; a glass, which shows the table
through it and is round, is drawn upright whatever its yaw. At yaw 0 nothing of this runs.

- table: wood with grain and plank seams (warm browns for dinner, oak to walnut for
  office; never as light as the silver, white or grey objects), lit by a gradient and a vignette;
  soft shadows fall down-right of objects.
- plate: ellipse in a light ceramic colour with a shaded rim and an inner well ring.
- saucer: a smaller plate with a second small ring at its centre (where the cup stands).
- bowl: saturated ceramic ellipse, dark inner wall, lighter bottom.
- fork: silver; narrow handle below, a head with four tines above.
- knife: silver blade above (rounded tip), a dark or white handle below.
- spoon: silver; an oval bowl above, a narrow handle below.
- cup / mug: a round body (diameter = box height) with a handle on the right; coloured rim
  around a dark drink or a pale empty inside; the mug's handle is thicker.
- glass: transparent: the table shows through, tinted light blue-grey, a bright rim ring.
- napkin: a cloth rectangle in a linen or solid colour, one fold line and a lighter half.
- monitor: a dark screen bar across the upper part, a neck and a base below it (narrower).
- keyboard: dark, white or silver rounded body with a grid of keys and a space bar.
- mouse: an elongated ellipse (black, grey, white) with a button split and a wheel.
- laptop: open, seen from above: dark screen above, silver deck with a keys block and
  trackpad below.
- notebook: pastel cover with a spiral binding (dark dots) down its left edge.
- pen: a thin coloured body, a darker cap and clip at the top, a pointed tip at the bottom.
- phone: a black rounded body with a bright (wallpaper) screen and a camera dot.
- lamp: a round metal shade (filling the box) with a bright bulb at its centre.
- book: a dark saturated cover, a darker spine band at the left, a cream page edge at the
  right and a light title block.
Then the whole picture gets a slight blur (the lens) and Gaussian luminance sensor noise.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, Sequence

import numpy as np
from PIL import Image, ImageChops, ImageDraw, ImageFilter

from lvdiffusor.geometry import corners
from lvdiffusor.names import DINNER, OFFICE
from lvdiffusor.scene import PixelFrame, SceneObject

RGB = tuple[int, int, int]

# Palettes: varied colours per category, chosen apart from the wood of the table.
TABLE_WOOD = {
    DINNER: [(150, 100, 62), (122, 78, 48), (170, 120, 75), (104, 66, 42), (140, 92, 58)],
    OFFICE: [(172, 130, 88), (142, 102, 68), (120, 86, 60), (180, 142, 100), (100, 74, 54)],
}
CERAMIC_LIGHT = [(246, 244, 238), (238, 234, 222), (228, 232, 236), (214, 228, 240), (222, 236, 222), (240, 240, 242)]
CERAMIC_STRONG = [(40, 90, 160), (170, 40, 45), (50, 130, 90), (220, 170, 40), (240, 238, 232), (30, 120, 140)]
CUP_COLOURS = [(245, 245, 242), (200, 40, 40), (40, 80, 170), (240, 200, 60), (60, 150, 100), (30, 30, 34)]
CLOTH = [(236, 232, 220), (200, 40, 50), (40, 60, 120), (70, 130, 80), (230, 190, 70), (250, 250, 250)]
SILVER = [(200, 202, 206), (186, 188, 194), (214, 214, 216)]
HANDLES = [(30, 30, 32), (240, 240, 238), (70, 70, 75), (196, 198, 204)]
DARK_DEVICE = [(28, 28, 30), (45, 46, 50), (60, 62, 66)]
KEYBOARD = [(30, 30, 34), (235, 235, 232), (190, 192, 196), (55, 58, 64)]
PASTEL = [(150, 200, 230), (240, 170, 170), (170, 220, 170), (245, 225, 140), (200, 180, 230), (250, 250, 245)]
BOOK = [(120, 30, 40), (30, 50, 100), (30, 90, 60), (190, 130, 30), (80, 40, 90), (20, 20, 24)]
PEN = [(30, 60, 170), (20, 20, 22), (190, 30, 30), (30, 130, 60)]
LAMP = [(30, 30, 32), (236, 236, 232), (40, 110, 80), (170, 40, 40)]
WALLPAPER = [(60, 120, 220), (220, 90, 140), (70, 190, 170), (240, 150, 60)]


def _pick(rng: np.random.Generator, palette: Sequence[RGB]) -> RGB:
    base = palette[int(rng.integers(len(palette)))]
    # A little colour variation, so no two objects are exactly alike.
    return tuple(int(np.clip(c + rng.normal(0, 5), 0, 255)) for c in base)  # type: ignore[return-value]


def _shade(c: RGB, f: float) -> RGB:
    return tuple(int(np.clip(v * f, 0, 255)) for v in c)  # type: ignore[return-value]


def _mix(a: RGB, b: RGB, t: float) -> RGB:
    return tuple(int(round(x + (y - x) * t)) for x, y in zip(a, b))  # type: ignore[return-value]


def _inset(box, fx: float, fy: float | None = None):
    """Returns the box shrunk about its centre by fractions fx, fy of its size."""
    x0, y0, x1, y1 = box
    fy = fx if fy is None else fy
    dx, dy = (x1 - x0) * fx / 2, (y1 - y0) * fy / 2
    return (x0 + dx, y0 + dy, x1 - dx, y1 - dy)


# --- the table ------------------------------------------------------------------------------


def _upsample(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    return np.asarray(Image.fromarray(a.astype(np.float32), mode="F").resize(size, Image.BICUBIC))


@lru_cache(maxsize=32)
def table_texture(size: tuple[int, int], scenario: str, variant: int, pixels_per_metre: float) -> tuple[Image.Image, Image.Image]:
    """Returns (table, table in shadow) for one of a few wood variants (cached: the same for
    every scene that draws it, so a scene pays only for its lighting)."""
    w, h = size
    rng = np.random.default_rng([variant, w, h, len(scenario)])
    palette = TABLE_WOOD.get(scenario, TABLE_WOOD[DINNER])
    base = np.array(palette[variant % len(palette)], dtype=np.float32)
    warp = _upsample(rng.standard_normal((max(h // 20, 2), max(w // 60, 2))), (w, h))
    v = np.arange(h, dtype=np.float32)[:, None] + 5.0 * warp
    period = rng.uniform(5.0, 9.0)
    rings = (0.5 + 0.5 * np.sin(2 * np.pi * v / period)) ** 3
    fibres = _upsample(rng.standard_normal((h, max(w // 50, 2))), (w, h))
    plank = max(int(rng.uniform(0.11, 0.2) * pixels_per_metre), 12)  # boards 11-20 cm wide
    rows = np.arange(h)
    plank_id = (rows + int(rng.integers(plank))) // plank
    plank_tone = rng.normal(0.0, 0.05, plank_id.max() + 2)[plank_id][:, None]
    seam = ((rows + int(rng.integers(plank))) % plank == 0)[:, None] * -0.25
    tone = 1.0 + 0.10 * (rings - 0.4) + 0.04 * fibres + plank_tone + seam
    table = np.clip(base[None, None, :] * tone[:, :, None], 0, 255).astype(np.uint8)
    shadow = (table.astype(np.float32) * 0.62).astype(np.uint8)
    return Image.fromarray(table), Image.fromarray(shadow)


@lru_cache(maxsize=8)
def _noise_image(size: tuple[int, int], sigma: float) -> Image.Image:
    """Returns luminance noise around 128, larger than the image; each scene crops its piece.

    One value per pixel for all three channels (as after a camera's demosaicing): it also
    halves the PNG's size and encoding time against independent channel noise.
    """
    w, h = size
    rng = np.random.default_rng([w, h, 7])
    noise = np.clip(np.rint(128.0 + rng.standard_normal((h + 64, w + 64)) * sigma), 0, 255).astype(np.uint8)
    return Image.fromarray(np.repeat(noise[:, :, None], 3, axis=2))


# --- the objects --------------------------------------------------------------------------


class Painter:
    """Draws silhouettes onto one image; `rng` picks colours and small variations."""

    def __init__(self, image: Image.Image, rng: np.random.Generator):
        self.image = image
        self.d = ImageDraw.Draw(image)
        self.rng = rng

    def ellipse(self, box, fill, outline=None, width=1):
        self.d.ellipse(box, fill=fill, outline=outline, width=width)

    def rect(self, box, fill, radius=0, outline=None, width=1):
        x0, y0, x1, y1 = box
        if x1 < x0 or y1 < y0:
            return
        r = min(radius, (x1 - x0) / 2, (y1 - y0) / 2)
        if r >= 1:
            self.d.rounded_rectangle(box, radius=r, fill=fill, outline=outline, width=width)
        else:
            self.d.rectangle(box, fill=fill, outline=outline, width=width)


def _plate(p: Painter, box, palette=CERAMIC_LIGHT):
    c = _pick(p.rng, palette)
    p.ellipse(box, fill=_shade(c, 0.88))
    p.ellipse(_inset(box, 0.05), fill=c)
    p.ellipse(_inset(box, p.rng.uniform(0.24, 0.32)), fill=_shade(c, 0.96), outline=_shade(c, 0.84), width=1)
    return c


def _saucer(p: Painter, box):
    c = _plate(p, box)
    p.ellipse(_inset(box, 0.58), fill=_shade(c, 0.9), outline=_shade(c, 0.8))


def _bowl(p: Painter, box):
    c = _pick(p.rng, CERAMIC_STRONG)
    p.ellipse(box, fill=c)
    p.ellipse(_inset(box, 0.1), fill=_shade(c, 0.62))
    p.ellipse(_inset(box, 0.45), fill=_shade(c, 0.85))


def _fork(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, SILVER)
    h = y1 - y0
    head = y0 + 0.32 * h
    p.rect(_hcentre(box, 0.42, head + 0.08 * h, y1), fill=c, radius=2)
    p.rect((x0, y0 + 0.12 * h, x1, head + 0.02 * h), fill=c, radius=2)
    # Three gaps between four tines, cut in the table's direction by darker slits.
    gap = _shade(c, 0.55)
    for k in (1, 2, 3):
        u = x0 + (x1 - x0) * k / 4
        p.d.line([(u, y0 + 0.12 * h), (u, y0 + 0.24 * h)], fill=gap, width=1)
    for k in range(4):
        u0 = x0 + (x1 - x0) * k / 4
        p.rect((u0 + 0.5, y0, u0 + (x1 - x0) / 4 - 0.5, y0 + 0.14 * h), fill=c)
    p.d.line([(x0 + (x1 - x0) * 0.35, head + 0.1 * h), (x0 + (x1 - x0) * 0.35, y1 - 2)], fill=_shade(c, 1.12))


def _knife(p: Painter, box):
    x0, y0, x1, y1 = box
    blade = _pick(p.rng, SILVER)
    handle = _pick(p.rng, HANDLES)
    h = y1 - y0
    split = y0 + p.rng.uniform(0.55, 0.62) * h
    p.rect((x0, y0, x1, split), fill=blade, radius=(x1 - x0) / 2)
    p.rect((x0, split - 1, x1, split + 1), fill=_shade(blade, 0.8))
    p.rect(_hcentre(box, 0.85, split + 1, y1), fill=handle, radius=2)
    p.d.line([(x0 + 1, y0 + 0.1 * h), (x0 + 1, split - 2)], fill=_shade(blade, 1.12))


def _spoon(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, SILVER)
    h = y1 - y0
    bowl_end = y0 + 0.36 * h
    p.rect(_hcentre(box, 0.36, bowl_end - 2, y1), fill=c, radius=2)
    p.ellipse((x0, y0, x1, bowl_end), fill=c)
    p.ellipse(_inset((x0, y0, x1, bowl_end), 0.3), fill=_shade(c, 0.88))


def _hcentre(box, frac, ya, yb):
    x0, _, x1, _ = box
    cx, half = (x0 + x1) / 2, (x1 - x0) * frac / 2
    return (cx - half, ya, cx + half, yb)


def _drinking(p: Painter, box, palette, handle_frac):
    """A cup or mug from above: a round body at the left, the handle at the right."""
    x0, y0, x1, y1 = box
    c = _pick(p.rng, palette)
    d = min(y1 - y0, x1 - x0)
    body = (x0, y0, x0 + d, y0 + d)
    cy = (y0 + y1) / 2
    t = (y1 - y0) * handle_frac
    p.rect((x0 + d * 0.8, cy - t, x1, cy + t), fill=c, radius=t)
    p.ellipse(body, fill=c)
    inside = (50, 30, 20) if p.rng.random() < 0.6 else _mix(c, (255, 255, 255), 0.5)
    p.ellipse(_inset(body, 0.16), fill=_shade(c, 0.8))
    p.ellipse(_inset(body, 0.24), fill=inside)


def _cup(p: Painter, box):
    _drinking(p, box, CUP_COLOURS, 0.12)


def _mug(p: Painter, box):
    _drinking(p, box, CUP_COLOURS, 0.2)


def _glass(p: Painter, box):
    # Transparent: blend the table inside the ring towards a light blue-grey, then the rim.
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    if x1 <= x0 or y1 <= y0:
        return
    crop = p.image.crop((x0, y0, x1 + 1, y1 + 1))
    tint = Image.new("RGB", crop.size, (210, 225, 235))
    mask = Image.new("L", crop.size, 0)
    ImageDraw.Draw(mask).ellipse((0, 0, crop.size[0] - 1, crop.size[1] - 1), fill=120)
    p.image.paste(Image.composite(tint, crop, mask), (x0, y0))
    p.ellipse(box, fill=None, outline=(236, 242, 248), width=3)
    p.ellipse(_inset(box, 0.18), fill=None, outline=(190, 205, 215), width=1)
    p.d.arc(_inset(box, 0.3), 200, 260, fill=(255, 255, 255), width=2)


def _napkin(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, CLOTH)
    p.rect(box, fill=_shade(c, 0.92), radius=2)
    fold = x0 + (x1 - x0) * p.rng.uniform(0.45, 0.6)
    p.rect((x0, y0, fold, y1), fill=c, radius=2)
    p.d.line([(fold, y0 + 1), (fold, y1 - 1)], fill=_shade(c, 0.75), width=1)
    p.rect(_inset(box, 0.12), fill=None, outline=_shade(c, 0.85))


def _monitor(p: Painter, box):
    x0, y0, x1, y1 = box
    frame = _pick(p.rng, DARK_DEVICE)
    h, w = y1 - y0, x1 - x0
    screen_end = y0 + 0.5 * h
    cx = (x0 + x1) / 2
    base_w = w * p.rng.uniform(0.3, 0.4)
    p.rect((cx - w * 0.05, screen_end - 1, cx + w * 0.05, y0 + 0.72 * h), fill=_shade(frame, 1.3))
    p.rect((cx - base_w / 2, y0 + 0.68 * h, cx + base_w / 2, y1), fill=frame, radius=4)
    p.rect((x0, y0, x1, screen_end), fill=frame, radius=3)
    glow = _mix((40, 60, 100), (90, 120, 170), p.rng.random())
    p.rect((x0 + 3, y0 + 3, x1 - 3, screen_end - 3), fill=glow)
    p.d.polygon([(x0 + w * 0.55, y0 + 3), (x0 + w * 0.7, y0 + 3), (x0 + w * 0.6, screen_end - 3),
                 (x0 + w * 0.45, screen_end - 3)], fill=_shade(glow, 1.25))


def _keys(p: Painter, area, rows, cols, key_colour):
    x0, y0, x1, y1 = area
    kw, kh = (x1 - x0) / cols, (y1 - y0) / rows
    for r in range(rows - 1):
        for k in range(cols):
            p.rect((x0 + k * kw + 1, y0 + r * kh + 1, x0 + (k + 1) * kw - 1, y0 + (r + 1) * kh - 1), fill=key_colour)
    r = rows - 1
    p.rect((x0 + cols * 0.3 * kw, y0 + r * kh + 1, x0 + cols * 0.7 * kw, y0 + (r + 1) * kh - 1), fill=key_colour)


def _keyboard(p: Painter, box):
    body = _pick(p.rng, KEYBOARD)
    p.rect(box, fill=body, radius=4)
    key = _shade(body, 1.35) if sum(body) < 300 else _shade(body, 0.82)
    _keys(p, _inset(box, 0.04, 0.12), 5, 15, key)


def _mouse(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, [(30, 30, 32), (150, 152, 158), (238, 238, 236)])
    p.ellipse(box, fill=c)
    cx, h = (x0 + x1) / 2, y1 - y0
    line = _shade(c, 0.6) if sum(c) > 300 else _shade(c, 2.2)
    p.d.line([(cx, y0 + 1), (cx, y0 + 0.4 * h)], fill=line, width=1)
    p.rect((cx - 2, y0 + 0.12 * h, cx + 2, y0 + 0.27 * h), fill=line, radius=1)


def _laptop(p: Painter, box):
    x0, y0, x1, y1 = box
    shell = _pick(p.rng, [(196, 198, 204), (120, 122, 128), (210, 210, 214)])
    h = y1 - y0
    hinge = y0 + 0.42 * h
    p.rect((x0, y0, x1, hinge), fill=(30, 30, 34), radius=3)
    p.rect((x0 + 4, y0 + 4, x1 - 4, hinge - 3), fill=_mix((40, 60, 100), (90, 120, 170), p.rng.random()))
    p.rect((x0, hinge, x1, y1), fill=shell, radius=3)
    _keys(p, (x0 + (x1 - x0) * 0.08, hinge + 0.06 * h, x1 - (x1 - x0) * 0.08, hinge + 0.33 * h), 4, 12, (45, 45, 50))
    w = x1 - x0
    p.rect((x0 + 0.35 * w, hinge + 0.38 * h, x0 + 0.65 * w, y1 - 0.04 * h), fill=_shade(shell, 0.9), radius=2)


def _notebook(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, PASTEL)
    p.rect(box, fill=c, radius=2)
    p.rect((x0, y0, x0 + 6, y1), fill=_shade(c, 0.85))
    for v in np.arange(y0 + 5, y1 - 3, 7):
        p.ellipse((x0 + 1, v, x0 + 5, v + 4), fill=(50, 50, 55))
    p.d.line([(x1 - 0.15 * (x1 - x0), y0), (x1 - 0.15 * (x1 - x0), y1)], fill=_shade(c, 0.7), width=2)


def _pen(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, PEN)
    h = y1 - y0
    cx = (x0 + x1) / 2
    p.rect((x0, y0, x1, y1 - 0.1 * h), fill=c, radius=(x1 - x0) / 2)
    p.rect((x0, y0, x1, y0 + 0.25 * h), fill=_shade(c, 0.6), radius=(x1 - x0) / 2)
    p.d.polygon([(x0, y1 - 0.1 * h), (x1, y1 - 0.1 * h), (cx, y1)], fill=(200, 200, 205))


def _phone(p: Painter, box):
    p.rect(box, fill=(22, 22, 24), radius=5)
    x0, y0, x1, y1 = box
    wall = _pick(p.rng, WALLPAPER)
    screen = _inset(box, 0.14, 0.08)
    p.rect(screen, fill=wall, radius=3)
    p.rect((screen[0], (screen[1] + screen[3]) / 2, screen[2], screen[3]), fill=_shade(wall, 0.75), radius=3)
    cx = (x0 + x1) / 2
    p.ellipse((cx - 2, y0 + 2, cx + 2, y0 + 6), fill=(10, 10, 12))


def _lamp(p: Painter, box):
    c = _pick(p.rng, LAMP)
    p.ellipse(box, fill=c)
    p.ellipse(_inset(box, 0.12), fill=_shade(c, 0.8))
    p.ellipse(_inset(box, 0.5), fill=(255, 244, 200))
    p.ellipse(_inset(box, 0.7), fill=(255, 255, 240))


def _book(p: Painter, box):
    x0, y0, x1, y1 = box
    c = _pick(p.rng, BOOK)
    w = x1 - x0
    p.rect(box, fill=(236, 228, 200), radius=1)
    p.rect((x0, y0, x1 - 0.05 * w, y1), fill=c, radius=1)
    p.rect((x0, y0, x0 + 0.12 * w, y1), fill=_shade(c, 0.7))
    p.rect((x0 + 0.3 * w, y0 + 0.2 * (y1 - y0), x1 - 0.2 * w, y0 + 0.35 * (y1 - y0)), fill=(230, 220, 190))


def _generic(p: Painter, box):
    """A category this renderer has no silhouette for (a vocabulary grown in conf/): a
    rounded block with a lighter top face, so it still fills its box."""
    c = _pick(p.rng, CERAMIC_STRONG)
    p.rect(box, fill=_shade(c, 0.8), radius=3)
    p.rect(_inset(box, 0.15), fill=c, radius=2)


DRAWERS: dict[str, Callable[[Painter, tuple], None]] = {
    "plate": _plate, "bowl": _bowl, "fork": _fork, "knife": _knife, "spoon": _spoon, "cup": _cup,
    "glass": _glass, "napkin": _napkin, "saucer": _saucer, "monitor": _monitor, "keyboard": _keyboard,
    "mouse": _mouse, "laptop": _laptop, "mug": _mug, "notebook": _notebook, "pen": _pen,
    "phone": _phone, "lamp": _lamp, "book": _book,
}
ROUND = {"plate", "bowl", "saucer", "glass", "lamp", "mouse", "cup", "mug"}
# Flat things first, things that stand on others last (a cup over its saucer).
LAYER = {"napkin": 0, "notebook": 0, "book": 0, "laptop": 1, "plate": 1, "saucer": 1, "keyboard": 1,
         "bowl": 2, "monitor": 2, "fork": 3, "knife": 3, "spoon": 3, "pen": 3, "phone": 3,
         "mouse": 3, "glass": 4, "cup": 5, "mug": 5, "lamp": 5}
# How dark an object's shadow is (a glass lets most light through).
SHADOW = {"glass": 50, "napkin": 70, "notebook": 80, "book": 90, "pen": 110}


def render(objects: Sequence[SceneObject], frame: PixelFrame, scenario: str, rng: np.random.Generator,
           noise_sigma: float = 3.0) -> Image.Image:
    """Returns the top-down RGB photo of `objects`, covering exactly the frame's workspace."""
    size = frame.size_px
    # The photo's conditions are drawn before any object, so that the table, light and noise
    # of a seed do not depend on what stands on the table.
    table, dark = table_texture(size, scenario, int(rng.integers(6)), float(frame.pixels_per_metre))
    shadow_offset = rng.uniform(2.0, 4.0, 2)
    light = _Light.draw(rng)
    boxes = [_pixel_box(frame, o) for o in objects]

    # Soft shadows: the footprints shifted down-right, blurred, darkening the table.
    # Drawn at half resolution: a soft shadow has no detail to lose, and blurs 4x faster.
    half = (max(size[0] // 2, 1), max(size[1] // 2, 1))
    mask = Image.new("L", half, 0)
    md = ImageDraw.Draw(mask)
    for o, (x0, y0, x1, y1) in zip(objects, boxes):
        if _turned(o):
            _turned_shadow(md, frame, o, shadow_offset, SHADOW.get(o.category, 130))
            continue
        b = tuple(v / 2 for v in (x0 + shadow_offset[0], y0 + shadow_offset[1], x1 + shadow_offset[0], y1 + shadow_offset[1]))
        _shadow(md, o.category, b, SHADOW.get(o.category, 130))
    mask = mask.filter(ImageFilter.BoxBlur(1)).filter(ImageFilter.BoxBlur(1)).resize(size, Image.BILINEAR)
    image = Image.composite(dark, table, mask)

    painter = Painter(image, rng)
    for k in sorted(range(len(objects)), key=lambda k: LAYER.get(objects[k].category, 3)):
        drawer = DRAWERS.get(objects[k].category, _generic)
        if _turned(objects[k]):
            _draw_turned(painter, drawer, boxes[k], objects[k].yaw)
        else:
            drawer(painter, boxes[k])

    image = image.filter(ImageFilter.BoxBlur(0.5))  # the lens: softens the drawn edges
    return light.apply(image, size, noise_sigma)


class _Light:
    """The light of one photo: a gradient, a vignette, a white balance, and its noise crop."""

    def __init__(self, theta, strength, vignette, white, noise_offset):
        self.theta, self.strength, self.vignette = theta, strength, vignette
        self.white, self.noise_offset = white, noise_offset

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "_Light":
        return cls(
            rng.uniform(0, 2 * np.pi),
            rng.uniform(0.06, 0.16),
            rng.uniform(0.05, 0.12),
            (1.0 + rng.normal(0, 0.02, 3)).astype(np.float32),
            tuple(int(v) for v in rng.integers(0, 64, 2)),
        )

    def apply(self, image: Image.Image, size, sigma: float) -> Image.Image:
        """Returns the image under this light, plus sensor noise.

        The light varies slowly, so it is computed on a coarse grid and stretched; the
        per-pixel work (multiply, gain, noise) runs in Pillow's C code.
        """
        w, h = size
        gx = np.linspace(-1.0, 1.0, max(w // 8, 2))[None, :]
        gy = np.linspace(-1.0, 1.0, max(h // 8, 2))[:, None]
        gain = 1.0 + self.strength * (np.cos(self.theta) * gx + np.sin(self.theta) * gy) - self.vignette * (gx * gx + gy * gy)
        gain = gain[:, :, None] * self.white
        top = float(gain.max())
        coarse = Image.fromarray(np.clip(np.rint(gain / top * 255.0), 0, 255).astype(np.uint8))
        lit = ImageChops.multiply(image, coarse.resize(size, Image.BILINEAR))
        lit = lit.point([min(255, int(round(v * top))) for v in range(256)] * 3)
        if sigma > 0:
            dx, dy = self.noise_offset
            noise = _noise_image(size, float(sigma)).crop((dx, dy, dx + w, dy + h))
            lit = ImageChops.add(lit, noise, scale=1.0, offset=-128)
        return lit


UPRIGHT = {"glass"}  # drawn upright whatever the yaw (round, and it shows the table through it)
TURN_PAD_PX = 2  # room around a turned object's layer for its anti-aliased edge


def _turned(o: SceneObject) -> bool:
    return o.yaw != 0.0 and o.category not in UPRIGHT


def _draw_turned(painter: Painter, drawer: Callable[[Painter, tuple], None], box, yaw: float) -> None:
    """Draws one object upright on a transparent layer of its own, turns the layer by `yaw`
    (counter-clockwise on the table, which the image shows with +y up) about the box's centre,
    and lays it on the picture. The drawer's random choices are the upright drawing's."""
    x0, y0, x1, y1 = box
    pad = TURN_PAD_PX
    size = (int(round(x1 - x0)) + 1 + 2 * pad, int(round(y1 - y0)) + 1 + 2 * pad)
    layer = Image.new("RGBA", size, (0, 0, 0, 0))
    drawer(Painter(layer, painter.rng), (pad, pad, pad + (x1 - x0), pad + (y1 - y0)))
    # Premultiplied while turning: the transparent black around it must not darken its edge.
    turned = layer.convert("RGBa").rotate(float(np.degrees(yaw)), resample=Image.BICUBIC, expand=True).convert("RGBA")
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    at = (int(round(cx - (turned.width - 1) / 2.0)), int(round(cy - (turned.height - 1) / 2.0)))
    painter.image.paste(turned, at, turned)


def _turned_shadow(md: ImageDraw.ImageDraw, frame: PixelFrame, o: SceneObject, offset, alpha: int) -> None:
    """Draws a turned object's shadow footprint (half resolution): its turned box, or the
    turned body of a round one (a cup's or mug's)."""
    ppm = frame.pixels_per_metre
    if o.category in ROUND:
        # The body: a disc of the box's smaller side, at the -width end for a cup or mug.
        d = min(o.width, o.height)
        shift = (o.width - d) / 2.0 if o.category in ("cup", "mug") else 0.0
        cx, cy = o.x - shift * np.cos(o.yaw), o.y - shift * np.sin(o.yaw)
        u, v = frame.to_pixels(cx, cy)
        r = d * ppm / 2.0
        md.ellipse(((u + offset[0] - r) / 2, (v + offset[1] - r) / 2, (u + offset[0] + r) / 2, (v + offset[1] + r) / 2),
                   fill=alpha)
        return
    pts = [frame.to_pixels(px, py) for px, py in corners([[o.x, o.y]], [[o.width, o.height]], o.yaw)[0]]
    md.polygon([((u + offset[0]) / 2, (v + offset[1]) / 2) for u, v in pts], fill=alpha)


def _shadow(md: ImageDraw.ImageDraw, category: str, b, alpha: int) -> None:
    """Draws the footprint that casts the shadow: the silhouette's outline, roughly."""
    x0, y0, x1, y1 = b
    if category == "monitor":  # the screen bar and the base, not the empty corners beside it
        h, cx, w = y1 - y0, (x0 + x1) / 2, x1 - x0
        md.rectangle((x0, y0, x1, y0 + 0.5 * h), fill=alpha)
        md.rectangle((cx - 0.18 * w, y0 + 0.5 * h, cx + 0.18 * w, y1), fill=alpha)
    elif category in ("cup", "mug"):  # the round body; the handle casts next to nothing
        d = min(y1 - y0, x1 - x0)
        md.ellipse((x0, y0, x0 + d, y0 + d), fill=alpha)
    elif category in ROUND:
        md.ellipse(b, fill=alpha)
    else:
        md.rounded_rectangle(b, radius=min(3, (x1 - x0) / 2, (y1 - y0) / 2), fill=alpha)


def _pixel_box(frame: PixelFrame, o: SceneObject) -> tuple[float, float, float, float]:
    # Inclusive pixel corners: the drawn silhouette covers pixels u0..u1 of the exclusive box.
    u0, v0, u1, v1 = frame.object_to_box(o)
    return (round(u0), round(v0), max(round(u1) - 1, round(u0)), max(round(v1) - 1, round(v0)))
