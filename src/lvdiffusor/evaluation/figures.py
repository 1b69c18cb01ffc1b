"""The evaluation's figures and tables: the paper's coverage chart and Table I, and ours besides
(KDE heat maps of relative positions, a gallery of goals, time per goal).

Built on matplotlib's object API with the Agg canvas (no pyplot state), written atomically.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import PowerNorm
from matplotlib.figure import Figure

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.methods import LABELS
from lvdiffusor.evaluation.metrics import KLConfig, kde_on_grid, pair_name, relative_grid, relative_positions
from lvdiffusor.io import atomic_path, write_text
from lvdiffusor.scene import Scene

DOMAIN_TITLES = {
    "dinner_vanilla": "DinnerTable (Vanilla)",
    "dinner_lefthanded": "DinnerTable (Left-handed)",
    "office_vanilla": "OfficeDesk (Vanilla)",
    "office_lefthanded": "OfficeDesk (Left-handed)",
}


def label(key: str) -> str:
    """Returns the paper's name of a method key (the key itself when unknown)."""
    return LABELS.get(key, key)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=fig.dpi, format="png", bbox_inches="tight")
    return path


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def method_order(keys: Sequence[str]) -> list[str]:
    """Returns method keys in the paper's order (ours, ablations, baselines), unknown ones last."""
    known = [k for k in LABELS if k in keys]
    return known + sorted(k for k in keys if k not in LABELS)


def coverage_chart(coverage: Mapping[str, Mapping[str, Mapping[str, float]]], path: str | Path) -> Path:
    """Returns `path` after drawing the coverage bars (mean +- std) of every method per domain.

    `coverage` is {domain: {method key: {"mean", "std"}}}, the paper's coverage figure.
    """
    domains = list(coverage)
    keys = method_order(sorted({k for d in domains for k in coverage[d]}))
    fig = _figure(2.2 + 2.0 * len(domains), 3.6)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(len(keys), 1)
    for j, key in enumerate(keys):
        means = [coverage[d].get(key, {}).get("mean", np.nan) for d in domains]
        stds = [coverage[d].get(key, {}).get("std", np.nan) for d in domains]
        xs = np.arange(len(domains)) + (j - (len(keys) - 1) / 2) * width
        ax.bar(xs, means, width, yerr=stds, capsize=2, label=label(key))
    ax.set_xticks(np.arange(len(domains)))
    ax.set_xticklabels([DOMAIN_TITLES.get(d, d) for d in domains], fontsize=8)
    ax.set_ylabel("coverage score (m², lower is better)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, ncols=min(len(keys), 5), loc="upper left")
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def kl_rows(methods: Mapping[str, Mapping], pairs: Sequence[str]) -> list[list[str]]:
    """Returns table rows [method, KL per pair...] with KL to 3 decimals, n/a when undefined."""
    rows = []
    for key in method_order(list(methods)):
        kl = methods[key].get("kl", {})
        rows.append([label(key)] + ["n/a" if kl.get(p) is None else f"{kl[p]:.3f}" for p in pairs])
    return rows


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Returns a GitHub Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_kl_table(methods: Mapping[str, Mapping], domain: Domain, folder: str | Path) -> tuple[Path, Path]:
    """Returns the paths of kl_table.md and kl_table.csv: KL(test || method) per category pair."""
    import csv

    pairs = [pair_name(a, b) for a, b in domain.kl_pairs]
    rows = kl_rows(methods, pairs)
    folder = Path(folder)
    md = folder / "kl_table.md"
    title = f"Marginal KL(test || generated) on {DOMAIN_TITLES.get(domain.name, domain.name)} (lower is better)\n\n"
    write_text(md, title + markdown_table(["Method"] + pairs, rows))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method"] + pairs)
    for key in method_order(list(methods)):
        kl = methods[key].get("kl", {})
        writer.writerow([key] + ["" if kl.get(p) is None else repr(float(kl[p])) for p in pairs])
    csv_path = folder / "kl_table.csv"
    write_text(csv_path, buf.getvalue())
    return md, csv_path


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
            if len(offsets) >= 3:
                p = kde_on_grid(offsets, grid, cfg).reshape(cfg.grid_size, cfg.grid_size)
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


def write_evaluation_figures(evaluation, domain: Domain, cfg: KLConfig, folder: str | Path, gallery_scenes: int) -> list[Path]:
    """Returns the files written into `folder` for one domain's Evaluation: KDE heat maps,
    gallery, time per goal, the KL table (Markdown and CSV) and the coverage of every test scene."""
    import csv

    folder = Path(folder)
    methods = evaluation.metrics["methods"]
    flat = {k: [layout for per_scene in v for layout in per_scene] for k, v in evaluation.layouts.items()}
    title = DOMAIN_TITLES.get(domain.name, domain.name)
    written = [
        kde_heatmaps(evaluation.test_scenes, flat, domain, cfg, {k: m["kl"] for k, m in methods.items()},
                     folder / "kde_relative_positions.png"),
        gallery(evaluation.test_scenes, evaluation.layouts, domain, folder / "gallery.png", gallery_scenes),
        time_chart({k: m["time_per_goal_s"] for k, m in methods.items()}, folder / "time_per_goal.png", title),
        *write_kl_table(methods, domain, folder),
    ]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["scene_id", "method", "coverage"])
    for key in method_order(list(evaluation.coverage)):
        for scene, value in zip(evaluation.test_scenes, evaluation.coverage[key]):
            writer.writerow([scene.id, key, repr(float(value))])
    write_text(folder / "coverage_per_scene.csv", buf.getvalue())
    written.append(folder / "coverage_per_scene.csv")
    return written
