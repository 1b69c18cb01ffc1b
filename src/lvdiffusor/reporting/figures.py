"""The evaluation's figures: the paper's coverage chart, and ours besides (KDE heat maps of
relative positions, a gallery of goals, the scenes where ours falls furthest behind
DALL-E-Bot-style, time per goal). Drawing only: the tables are in lvdiffusor.reporting.tables.

Built on matplotlib's object API with the Agg canvas (no pyplot state), written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import PowerNorm
from matplotlib.figure import Figure

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.metrics import KLConfig, kde_on_grid, pair_name, relative_grid, relative_positions
from lvdiffusor.io import atomic_path
from lvdiffusor.names import TEST_SETS, label, method_order
from lvdiffusor.scene import Scene

# The baseline that behind_figure() sets ours against: the paper's strongest one.
BEHIND_RIVAL = "dallebot"


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=fig.dpi, format="png", bbox_inches="tight")
    return path


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def coverage_chart(coverage: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]], path: str | Path,
                   titles: Mapping[str, str] | None = None) -> Path:
    """Returns `path` after drawing the coverage bars of every method per domain, one panel per
    test set: the paper's coverage figure, with the 95% interval over seeds as error bars.

    `coverage` is {test set: {domain: {method key: {"mean", "ci95"}}}}; `titles` names the domains.
    """
    titles = titles or {}
    panels = [(name, per) for name, per in coverage.items() if per]
    fig = _figure(2.2 + 2.2 * max(len(per) for _, per in panels), 3.4 * len(panels))
    for row, (name, per) in enumerate(panels, start=1):
        ax = fig.add_subplot(len(panels), 1, row)
        domains = list(per)
        keys = method_order(sorted({k for d in domains for k in per[d]}))
        width = 0.8 / max(len(keys), 1)
        for j, key in enumerate(keys):
            means = [per[d].get(key, {}).get("mean", np.nan) for d in domains]
            errs = [per[d].get(key, {}).get("ci95") or 0.0 for d in domains]
            xs = np.arange(len(domains)) + (j - (len(keys) - 1) / 2) * width
            ax.bar(xs, means, width, yerr=errs, capsize=2, label=label(key))
        ax.set_xticks(np.arange(len(domains)))
        ax.set_xticklabels([titles.get(d, d) for d in domains], fontsize=8)
        ax.set_ylabel("coverage (m², lower is better)", fontsize=8)
        ax.set_title(TEST_SETS.get(name, name),
                     fontsize=9)
        ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
        if row == 1:
            ax.legend(fontsize=7, ncols=min(len(keys), 4), loc="upper left")
    return _save(fig, path)










def kde_heatmaps(
    test_scenes: Sequence[Scene],
    layouts: Mapping[str, Sequence[Scene]],
    domain: Domain,
    cfg: KLConfig,
    kl: Mapping[str, Mapping[str, float | None]],
    path: str | Path,
) -> Path:
    """Returns `path` after drawing, per category pair (rows), the KDE of the relative position
    in the test set and in every method's goals (columns), with the KL in each title.

    `layouts` maps a method key to all its generated layouts (flattened over scenes and K).
    """
    keys = method_order(list(layouts))
    columns = [("test", "Test set", test_scenes)] + [(k, label(k), layouts[k]) for k in keys]
    pairs = domain.kl_pairs
    ws = domain.ws
    fig = _figure(2.3 * len(columns), 1.9 * len(pairs) + 0.4)
    grid = relative_grid(domain, cfg.grid_size)
    extent = (-ws.width, ws.width, -ws.height, ws.height)
    for r, (a, b) in enumerate(pairs):
        name = pair_name(a, b)
        for c, (key, title, scenes) in enumerate(columns):
            ax = fig.add_subplot(len(pairs), len(columns), r * len(columns) + c + 1)
            offsets = relative_positions(scenes, a, b)
            ax.set_xticks([])
            ax.set_yticks([])
            p = kde_on_grid(offsets, grid, cfg) if len(offsets) >= 3 else None
            if p is not None:
                p = p.reshape(cfg.grid_size, cfg.grid_size)
                # A power norm keeps a broad density visible beside a sharply peaked one.
                ax.imshow(p, origin="lower", extent=extent, cmap="magma", aspect="equal", norm=PowerNorm(0.5))
            else:
                ax.text(0.5, 0.5, f"{len(offsets)} offsets", ha="center", va="center", transform=ax.transAxes)
            ax.plot([0], [0], marker="+", color="white", markersize=6)
            value = None if key == "test" else kl.get(key, {}).get(name)
            suffix = "" if key == "test" else (" KL n/a" if value is None else f" KL {value:.2f}")
            ax.set_title(f"{title}{suffix}", fontsize=7)
            if c == 0:
                ax.set_ylabel(f"{name}\n(+ = {a})", fontsize=7)
    return _save(fig, path)


def gallery(
    test_scenes: Sequence[Scene],
    layouts: Mapping[str, Sequence[Sequence[Scene]]],
    domain: Domain,
    path: str | Path,
    num_scenes: int,
) -> Path:
    """Returns `path` after drawing, with lvdiffusor.render, the first `num_scenes` test scenes
    (top row) and the first goal of every method for each of them (one row per method)."""
    from lvdiffusor.render import render_grid

    n = min(num_scenes, len(test_scenes))
    scenes, titles = [], []
    for s in test_scenes[:n]:
        scenes.append(s)
        titles.append(f"Test: {s.id}")
    for key in method_order(list(layouts)):
        for i in range(n):
            scenes.append(layouts[key][i][0])
            titles.append(f"{label(key)}: {test_scenes[i].id}")
    return render_grid(scenes, domain, path, titles=titles, ncols=n)


def furthest_behind(test_scenes: Sequence[Scene], goals: Mapping[str, Sequence[np.ndarray]], num_scenes: int,
                    rival: str, ours: str = "ours") -> list[tuple[int, int, int, float, float]]:
    """Returns up to `num_scenes` tuples (scene index, ours' closest goal, the rival's closest goal,
    ours' coverage, the rival's coverage) of the test scenes where ours' coverage score is furthest
    above `rival`'s, the worst first: where ours loses most, or, where it is closer in every scene,
    where it comes nearest to losing. The closest goal is the one the coverage score takes."""
    from lvdiffusor.evaluation.metrics import matching_distances

    rows = []
    for i, scene in enumerate(test_scenes):
        dist = {key: matching_distances(scene, np.asarray(goals[key][i])[..., :2]).tolist() for key in (ours, rival)}
        a, b = int(np.argmin(dist[ours])), int(np.argmin(dist[rival]))
        rows.append((i, a, b, dist[ours][a], dist[rival][b]))
    rows.sort(key=lambda r: (-(r[3] - r[4]), r[0]))
    return rows[:max(0, num_scenes)]


def behind_figure(test_scenes: Sequence[Scene], goals: Mapping[str, Sequence[np.ndarray]], domain: Domain,
                  path: str | Path, num_scenes: int, rival: str, ours: str = "ours") -> Path:
    """Returns `path` after drawing furthest_behind()'s scenes, one column each: the test layout,
    ours' closest goal and the rival's closest goal, each titled with its coverage score (m²)."""
    from lvdiffusor.render import render_grid

    rows = furthest_behind(test_scenes, goals, num_scenes, rival, ours)
    tests = [test_scenes[i] for i, *_ in rows]
    scenes = (tests + [s.with_poses(np.asarray(goals[ours][i])[a]) for s, (i, a, *_) in zip(tests, rows)]
              + [s.with_poses(np.asarray(goals[rival][i])[b]) for s, (i, _, b, *_) in zip(tests, rows)])
    titles = ([f"Test: {s.id}" for s in tests]
              + [f"{label(ours)}: closest goal, {c:.4f} m²" for *_, c, _ in rows]
              + [f"{label(rival)}: closest goal, {c:.4f} m²" for *_, c in rows])
    return render_grid(scenes, domain, path, titles=titles, ncols=len(rows))


def time_chart(seconds_per_goal: Mapping[str, float], path: str | Path, title: str = "") -> Path:
    """Returns `path` after drawing the time per goal of every method (log scale)."""
    keys = method_order(list(seconds_per_goal))
    fig = _figure(5.0, 0.5 + 0.4 * len(keys))
    ax = fig.add_subplot(1, 1, 1)
    values = [max(seconds_per_goal[k], 1e-7) for k in keys]
    ax.barh([label(k) for k in keys], values, color="#4c72b0")
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("seconds per goal (log scale)")
    for y, v in enumerate(values):
        ax.text(v, y, f" {v:.3g} s", va="center", fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return _save(fig, path)
