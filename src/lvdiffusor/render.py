"""Top-down drawings of layouts: the workspace, each object's box coloured by category and turned
by its yaw, the user's side marked. An object whose symmetry is not full carries a heading mark:
a line along its width axis (pi: either way is the same object), or a notch on the +width side
(none: the side a cup's handle is on). Used by `lvd render` and by the evaluation galleries.

Figures are built on matplotlib's object API with the Agg canvas (no pyplot state), so drawing
is safe inside stages and tests, and the pixel size of a grid is fixed by `grid_size_px`.

A grid is bounded: at most MAX_PANELS panels and MAX_SIDE_PX pixels a side (Agg's own limit is
2**16, and a figure of thousands of axes takes minutes before it fails), and an object is drawn
only while its box stays within MAX_REACH_M of the workspace (a coordinate of 1e300 overflows
the renderer's transforms). What is beyond is refused with a RenderError naming the scene, the
object and the field, before anything is drawn. Titles and labels are cut to MAX_TITLE_CHARS
and drawn as plain text (never mathtext, whose parser raises on a "$" in an id).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError, quote_id
from lvdiffusor.geometry import corners
from lvdiffusor.io import atomic_path
from lvdiffusor.scene import Scene

# One panel is PANEL_WIDTH_IN wide at DPI; its height follows the workspace's aspect ratio plus
# room for the title above and the user's side below.
DPI = 100
PANEL_WIDTH_IN = 4.0
MARGIN_M = 0.04  # white space around the workspace, in table metres
USER_BAND_M = 0.08  # the strip below the near edge where the user sits
TITLE_IN = 0.35

MAX_PANELS = 256
MAX_SIDE_PX = 32_768
MAX_REACH_M = 1e3  # how far beyond the workspace's edge a box may reach and still be drawn
MAX_TITLE_CHARS = 80

TABLE_COLOUR = "#efe6d2"
OUT_OF_WORKSPACE_COLOUR = "#d62728"


class RenderError(LvdError, ValueError):
    """Nothing (or something undrawable) was given to draw."""


def category_colour(domain: Domain, category: str) -> tuple[float, float, float, float]:
    """Returns the RGBA colour of a category: its vocabulary index in a qualitative map.

    The index is fixed by the domain's vocabulary order, so a category keeps its colour across
    every figure of a domain. A category outside the vocabulary is drawn grey.
    """
    if category not in domain.vocabulary:
        return (0.6, 0.6, 0.6, 1.0)
    cmap = matplotlib.colormaps["tab10" if len(domain.categories) <= 10 else "tab20"]
    return cmap(domain.category_index(category) % cmap.N)


def _extent(domain: Domain) -> tuple[float, float, float, float]:
    """Returns (x0, x1, y0, y1) of the drawn area in metres."""
    hx, hy = domain.ws.width / 2.0, domain.ws.height / 2.0
    return (-hx - MARGIN_M, hx + MARGIN_M, -hy - MARGIN_M - USER_BAND_M, hy + MARGIN_M)


def panel_size_in(domain: Domain) -> tuple[float, float]:
    """Returns (width, height) of one panel in inches."""
    x0, x1, y0, y1 = _extent(domain)
    axes_h = PANEL_WIDTH_IN * (y1 - y0) / (x1 - x0)
    return (PANEL_WIDTH_IN, axes_h + TITLE_IN)


def grid_size_px(n_scenes: int, domain: Domain, ncols: int = 4) -> tuple[int, int]:
    """Returns the (width, height) in pixels of the PNG that `render_grid` writes."""
    cols = max(1, min(ncols, n_scenes))
    rows = math.ceil(n_scenes / cols)
    w, h = panel_size_in(domain)
    return (int(round(cols * w * DPI)), int(round(rows * h * DPI)))


def grid_limits(domain: Domain) -> tuple[int, int]:
    """Returns (columns, rows) of the largest grid of `domain`'s panels within MAX_SIDE_PX."""
    w, h = panel_size_in(domain)
    return (max(1, min(MAX_PANELS, int(MAX_SIDE_PX // (w * DPI)))),
            max(1, min(MAX_PANELS, int(MAX_SIDE_PX // (h * DPI)))))


def undrawable_field(obj, domain: Domain) -> str | None:
    """Returns why `obj` cannot be drawn, naming its field ("field 'x': ..."), or None.

    A size that is not finite, an infinite x or y (NaN is no pose, which a panel counts), or a
    box reaching further than MAX_REACH_M beyond the workspace's edge, is refused: the drawing
    would show nothing of it, and the renderer hangs or overflows on coordinates like 1e300.
    """
    hx, hy = domain.ws.width / 2.0, domain.ws.height / 2.0
    for name, half in (("width", hx), ("height", hy)):
        v = getattr(obj, name)
        if not (math.isfinite(v) and 0 < v <= 2 * (half + MAX_REACH_M)):
            return f"field {name!r}: {v:g} m is not a size that can be drawn (at most {2 * (half + MAX_REACH_M):g} m)"
    for name, half, size in (("x", hx, obj.width), ("y", hy, obj.height)):
        v = getattr(obj, name)
        if math.isnan(v):  # no pose: not drawn, but counted in the panel's note
            continue
        if not abs(v) + size / 2 <= half + MAX_REACH_M:
            return (f"field {name!r}: {v:g} puts the object more than {MAX_REACH_M:g} m beyond the "
                    f"{domain.ws.width:g} m x {domain.ws.height:g} m workspace; it cannot be drawn")
    return None


def short_title(title: str) -> str:
    """Returns `title` on one line (control characters escaped) and at most MAX_TITLE_CHARS
    long: matplotlib lays out every character of a title, and a 10 MB one does not finish."""
    title = str(title)
    shown = "".join(c if c.isprintable() else repr(c)[1:-1] for c in title[:MAX_TITLE_CHARS])
    if len(title) > MAX_TITLE_CHARS or len(shown) > MAX_TITLE_CHARS:
        shown = shown[:MAX_TITLE_CHARS - 3] + "..."
    return shown


def draw_scene(ax: Axes, scene: Scene, domain: Domain, title: str | None = None) -> None:
    """Draws `scene` top-down on `ax` in the table frame (+x right, +y away from the user).

    Objects whose box leaves the workspace get a red dashed outline; objects without a pose
    are not drawn but counted in a note, so a missing pose is never mistaken for a tidy table.
    """
    ws = domain.ws
    x0, x1, y0, y1 = _extent(domain)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)
    ax.add_patch(
        Rectangle((-ws.width / 2, -ws.height / 2), ws.width, ws.height,
                  facecolor=TABLE_COLOUR, edgecolor="#6b5a3e", linewidth=1.2, zorder=0)
    )
    # The user sits at the near edge (-y); say which hand they use, since the rules depend on it.
    near = -ws.height / 2
    ax.plot([-ws.width / 2, ws.width / 2], [near, near], color="#333333", linewidth=3, zorder=1)
    ax.text(0.0, near - USER_BAND_M / 2, f"user ({domain.handedness}-handed)",
            ha="center", va="center", fontsize=7, color="#333333")

    unplaced = 0
    for order, obj in enumerate(scene.objects):
        if not obj.has_pose:
            unplaced += 1
            continue
        outside = not ws.contains(obj)
        style = dict(facecolor=category_colour(domain, obj.category), alpha=0.75,
                     edgecolor=OUT_OF_WORKSPACE_COLOUR if outside else "black",
                     linestyle="--" if outside else "-",
                     linewidth=1.2 if outside else 0.6, zorder=2 + order)
        if obj.yaw == 0.0:
            bx0, by0, _, _ = obj.bounds()
            ax.add_patch(Rectangle((bx0, by0), obj.width, obj.height, **style))
        else:
            ax.add_patch(Polygon(corners([[obj.x, obj.y]], [[obj.width, obj.height]], obj.yaw)[0], closed=True, **style))
        _heading_mark(ax, obj, domain.symmetry(obj.category) if obj.category in domain.vocabulary else "full",
                      zorder=2 + order)
        # Tall thin objects (cutlery, pens) read better with the label along their length.
        turn = (90.0 if obj.height > 1.6 * obj.width else 0.0) + math.degrees(obj.yaw)
        turn %= 180.0  # upright or reading from the left, never upside down
        ax.text(obj.x, obj.y, short_title(obj.category), ha="center", va="center", fontsize=6, parse_math=False,
                rotation=turn - 180.0 if turn > 90.0 else turn, zorder=100,
                clip_on=True, color="black")
    if unplaced:
        ax.text(x1, y1, f"{unplaced} without pose", ha="right", va="top", fontsize=6,
                color=OUT_OF_WORKSPACE_COLOUR)
    ax.set_title(short_title(title) if title is not None else quote_id(scene.id, MAX_TITLE_CHARS), fontsize=8,
                 parse_math=False)


def _heading_mark(ax: Axes, obj, symmetry: str, zorder: int) -> None:
    """Draws the heading of an object whose symmetry is not full: its width axis (pi), or a notch
    from the centre to the middle of its +width side (none)."""
    if symmetry == "full":
        return
    u = (math.cos(obj.yaw), math.sin(obj.yaw))
    half = obj.width / 2.0
    if symmetry == "pi":
        xs, ys = [obj.x - 0.8 * half * u[0], obj.x + 0.8 * half * u[0]], [obj.y - 0.8 * half * u[1], obj.y + 0.8 * half * u[1]]
    else:
        xs, ys = [obj.x + 0.3 * half * u[0], obj.x + half * u[0]], [obj.y + 0.3 * half * u[1], obj.y + half * u[1]]
    ax.plot(xs, ys, color="black", linewidth=1.0 if symmetry == "none" else 0.5, solid_capstyle="butt",
            zorder=zorder + 0.5)


def render_grid(
    scenes: Sequence[Scene],
    domain: Domain,
    path: str | Path,
    titles: Sequence[str] | None = None,
    ncols: int = 4,
) -> Path:
    """Returns `path` after writing a PNG of `scenes` in a grid of `ncols` columns, atomically."""
    if not scenes:
        raise RenderError(f"{path}: no scenes to draw")
    if titles is not None and len(titles) != len(scenes):
        raise ValueError(f"{len(titles)} titles for {len(scenes)} scenes")
    if ncols < 1:
        raise RenderError(f"ncols must be at least 1, got {ncols}")
    cols = min(ncols, len(scenes))
    rows = math.ceil(len(scenes) / cols)
    w_px, h_px = grid_size_px(len(scenes), domain, ncols)
    if len(scenes) > MAX_PANELS or max(w_px, h_px) > MAX_SIDE_PX:
        raise RenderError(f"{path}: {len(scenes):,} panels in {cols:,} columns make a {w_px:,} x {h_px:,} px image; "
                          f"at most {MAX_PANELS} panels and {MAX_SIDE_PX:,} px a side are drawn")
    for scene in scenes:
        for k, obj in enumerate(scene.objects):
            why = undrawable_field(obj, domain)
            if why is not None:
                raise RenderError(f"scene {quote_id(scene.id)}: object {k}: {why}")
    fig = Figure(figsize=(w_px / DPI, h_px / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    panel_w, panel_h = panel_size_in(domain)
    title_frac = TITLE_IN / panel_h
    for k, scene in enumerate(scenes):
        r, c = divmod(k, cols)
        # Axes placed by hand (figure fractions) so every panel has the same size and the PNG
        # has exactly grid_size_px pixels, which tight layouts would not promise.
        left = c / cols
        bottom = 1.0 - (r + 1) / rows
        ax = fig.add_axes((left, bottom, 1.0 / cols, (1.0 - title_frac) / rows))
        draw_scene(ax, scene, domain, titles[k] if titles is not None else None)
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    return path
