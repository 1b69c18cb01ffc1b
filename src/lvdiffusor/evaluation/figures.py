"""The evaluation's figures and tables: the paper's coverage chart and Table I, and ours besides
(KDE heat maps of relative positions, a gallery of goals, the scenes where ours falls
furthest behind DALL-E-Bot-style, time per goal).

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

# The baseline that behind_figure() sets ours against: the paper's strongest one.
BEHIND_RIVAL = "dallebot"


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
        ax.set_title({"pipeline": "the pipeline's test split", "benchmark": "the hand-made benchmark"}.get(name, name),
                     fontsize=9)
        ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
        if row == 1:
            ax.legend(fontsize=7, ncols=min(len(keys), 4), loc="upper left")
    return _save(fig, path)


def interval_text(m: Mapping | None, digits: int = 4) -> str:
    """Returns "mean ± ci95" of an aggregated score ("mean" alone with one seed, n/a when missing)."""
    if m is None:
        return "n/a"
    ci = m.get("ci95")
    return f"{m['mean']:.{digits}f}" + ("" if ci is None else f" ± {ci:.{digits}f}")


def divergence_rows(methods: Mapping[str, Mapping], pairs: Sequence[str], div: str = "kl") -> list[list[str]]:
    """Returns table rows [method, mean ± ci95 of `div` ("kl" or "js") per pair...]."""
    return [[label(key)] + [interval_text(methods[key].get(div, {}).get(p), 3) for p in pairs]
            for key in method_order(list(methods))]


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Returns a GitHub Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_divergence_tables(methods: Mapping[str, Mapping], domain: Domain, folder: str | Path, prefix: str) -> list[Path]:
    """Returns the paths of `prefix`divergences.md and .csv: KL(test || method) and JS per pair."""
    import csv

    pairs = [pair_name(a, b) for a, b in domain.kl_pairs]
    folder = Path(folder)
    title = domain.title
    md = folder / f"{prefix}divergences.md"
    write_text(md, f"Marginal KL(test || generated) on {title} (lower is better; mean ± 95% interval over seeds)\n\n"
               + markdown_table(["Method"] + pairs, divergence_rows(methods, pairs, "kl"))
               + "\nJensen-Shannon divergence (nats, at most log 2 = 0.693)\n\n"
               + markdown_table(["Method"] + pairs, divergence_rows(methods, pairs, "js")))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method", "divergence"] + pairs)
    for key in method_order(list(methods)):
        for div in ("kl", "js"):
            values = methods[key].get(div, {})
            writer.writerow([key, div] + ["" if values.get(p) is None else repr(values[p]["mean"]) for p in pairs])
    csv_path = folder / f"{prefix}divergences.csv"
    write_text(csv_path, buf.getvalue())
    return [md, csv_path]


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
    from lvdiffusor.evaluation.metrics import matching_distance

    rows = []
    for i, scene in enumerate(test_scenes):
        dist = {key: [matching_distance(scene, g) for g in np.asarray(goals[key][i], dtype=np.float64)]
                for key in (ours, rival)}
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
    scenes = (tests + [s.with_positions(np.asarray(goals[ours][i])[a]) for s, (i, a, *_) in zip(tests, rows)]
              + [s.with_positions(np.asarray(goals[rival][i])[b]) for s, (i, _, b, *_) in zip(tests, rows)])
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


def write_test_set_figures(name: str, t: Mapping, scenes: Sequence[Scene], goals: Mapping[str, Sequence[np.ndarray]],
                           domain: Domain, cfg: KLConfig, folder: str | Path, gallery_scenes: int) -> list[Path]:
    """Returns the files of test set `name` written into `folder` (each name prefixed by it): the KDE
    heat maps and the gallery of one seed's `goals`, the scenes where ours falls furthest behind
    DALL-E-Bot-style (behind_figure, where both are there), the divergence tables of its metrics
    `t` and the per-scene coverage."""
    import csv

    from lvdiffusor.evaluation.metrics import goal_scenes

    folder = Path(folder)
    layouts = {k: [[g for g in goal_scenes(s, xy)] for s, xy in zip(scenes, per_scene)]
               for k, per_scene in goals.items()}
    flat = {k: [g for per in v for g in per] for k, v in layouts.items()}
    kl = {k: {p: (v or {}).get("mean") for p, v in m["kl"].items()} for k, m in t["methods"].items()}
    written = [
        kde_heatmaps(scenes, flat, domain, cfg, kl, folder / f"{name}_kde_relative_positions.png"),
        *write_divergence_tables(t["methods"], domain, folder, f"{name}_"),
    ]
    if gallery_scenes and scenes:  # eval.gallery_scenes 0: no scenes drawn
        written.append(gallery(scenes, layouts, domain, folder / f"{name}_gallery.png", gallery_scenes))
        if {"ours", BEHIND_RIVAL} <= set(goals):
            written.append(behind_figure(scenes, goals, domain, folder / f"{name}_behind_{BEHIND_RIVAL}.png",
                                         gallery_scenes, BEHIND_RIVAL))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["scene_id", "method", "coverage", "goal_distance"])
    for key in method_order(list(t["per_scene"])):
        per = t["per_scene"][key]
        for sid, cov, dist in zip(t["scene_ids"], per["coverage"], per["goal_distance"]):
            writer.writerow([sid, key, repr(float(cov)), repr(float(dist))])
    write_text(folder / f"{name}_coverage_per_scene.csv", buf.getvalue())
    return written + [folder / f"{name}_coverage_per_scene.csv"]


def write_time_chart(metrics: Mapping, domain: Domain, folder: str | Path) -> Path:
    """Returns time_per_goal.png in `folder`: every method's time per goal on the first test set."""
    first = next(iter(metrics["test_sets"].values()))
    return time_chart({k: m["time_per_goal_s"] for k, m in first["methods"].items()},
                      Path(folder) / "time_per_goal.png", domain.title)
