"""Fits the pixel detector's prototypes on rendered scenes: `python -m lvdiffusor.jobs.fit_prototypes`.

For each scenario it renders the train prompts of its vanilla domain drawn with FIT_SEED (a
prompts seed no test and no pipeline run uses; the scene seeds are stored with the result so
tests can check they are disjoint), segments each image, matches the components to what the
renderer drew (IoU >= 0.5, objects that overlap no other only), and keeps per category the
mean and spread of each shape/colour feature as the classifier reads the object when it reads it
right (PixelDetector.features_at: its pixels turned upright by its drawn yaw), plus the blur's
widening of the boxes (edge_px), and of turned box-like objects' boxes, which are drawn turned
and resampled (edge_turned_px; and per category along its width and its length, `edge_turned` in
its table, where MIN_EDGE_SAMPLES of it were measured: a thin pen's width widens by 1.7 times as
much as a phone's, its length by less than half as much).
The result is pixel_prototypes.json beside pixels.py.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from typing import Sequence

import numpy as np

from lvdiffusor.config import load_params
from lvdiffusor.detect.metrics import isolated, match
from lvdiffusor.detect.pixels import FEATURES, PROTOTYPES_FILE, PixelDetector
from lvdiffusor.domains import Domain, load_domain
from lvdiffusor.io import write_json
from lvdiffusor.scene import PixelFrame

FIT_SEED = 424242
# A feature's spread is never taken below this: a category seen in one colour only must not
# reject the next colour outright.
STD_FLOOR = 0.05
# A category's own turned widening is kept when measured on this many objects (else the scenario's).
MIN_EDGE_SAMPLES = 20


def _blank(domain: Domain) -> dict:
    zeros = {c: {"mean": [0.0] * len(FEATURES), "std": [1.0] * len(FEATURES)} for c in domain.categories}
    return {"scenarios": {domain.scenario: zeros}, "edge_px": {}}


def fit_scenario(params, domain: Domain, count: int) -> tuple[dict, float, float | None, list[int]]:
    """Returns ({category: {mean, std, n[, edge_turned]}}, edge_px, edge_turned_px, scene seeds)
    fitted on `count` renders (edge_turned_px None when no box-like object was drawn turned;
    a category's edge_turned, its widening along its width and its length, where measured on
    MIN_EDGE_SAMPLES objects)."""
    from lvdiffusor.prompting import make_prompts
    from lvdiffusor.vlm import make_vlm

    prompts = make_prompts(domain, FIT_SEED)
    prompts = prompts[prompts["split"] == "train"].head(count)
    seeds = [int(s) for s in prompts["seed"]]
    images = make_vlm(params.vlm, domain).generate(prompts["prompt"].tolist(), seeds)
    detector = PixelDetector(params.detector, domain, prototypes=_blank(domain))
    feats: dict[str, list[np.ndarray]] = defaultdict(list)
    edges: list[float] = []
    own_edges: dict[str, list[list[float]]] = defaultdict(list)
    for gen in images:
        frame = PixelFrame.for_image(domain.ws, gen.image.width)
        seg = detector.segment(gen.image)
        comps = detector.components(seg)
        boxes = [frame.box_to_object("?", *c.box) for c in comps]
        truth = gen.truth or []
        alone = isolated(truth)
        for t, d, _ in match(truth, boxes):
            if not alone[t]:
                continue
            # Features as the classifier reads the object when it reads it right: its pixels
            # turned upright by the yaw it was drawn at.
            feats[truth[t].category].append(detector.features_at(comps[d], seg, truth[t].yaw))
            if truth[t].yaw == 0.0:  # the blur's widening of upright boxes
                edges.append((boxes[d].width - truth[t].width) * frame.pixels_per_metre / 2)
                edges.append((boxes[d].height - truth[t].height) * frame.pixels_per_metre / 2)
            elif domain.symmetry(truth[t].category) == "pi":
                # A turned box-like object is drawn turned (resampled), which widens it more: its
                # smallest box against what was drawn, where that box lies along the drawn yaw.
                widening = _turned_edge(detector, comps[d], truth[t], frame.pixels_per_metre)
                if widening:
                    own_edges[truth[t].category].append(widening)
    table = {}
    for cat in domain.categories:
        rows = np.array(feats.get(cat, []))
        if len(rows) < 3:
            raise SystemExit(f"fit: only {len(rows)} clean samples of {cat!r}; render more scenes")
        table[cat] = {
            "mean": np.round(rows.mean(axis=0), 4).tolist(),
            "std": np.round(np.maximum(rows.std(axis=0), STD_FLOOR), 4).tolist(),
            "n": int(len(rows)),
        }
        if len(own_edges.get(cat, [])) >= MIN_EDGE_SAMPLES:
            table[cat]["edge_turned"] = np.round(np.median(own_edges[cat], axis=0), 3).tolist()
    turned_edges = [e for rows in own_edges.values() for row in rows for e in row]  # all categories together
    return table, float(np.median(edges)), (float(np.median(turned_edges)) if turned_edges else None), seeds


def _turned_edge(detector: PixelDetector, comp, truth, ppm: float) -> list[float]:
    """Returns the widening (pixels per side) of a turned object's smallest box along its width and
    height, or [] where that box does not lie along the drawn yaw (within 2 degrees, modulo a
    quarter turn)."""
    _, ext, angle = detector._box_of(comp.piece)
    k = round((-angle - truth.yaw) / (math.pi / 2))  # the quarter turns between box and object
    if abs(-angle - truth.yaw - k * math.pi / 2) > math.radians(2.0):
        return []
    w, h = (ext[1], ext[0]) if k % 2 else (ext[0], ext[1])
    return [(w - truth.width * ppm) / 2, (h - truth.height * ppm) / 2]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lvdiffusor.jobs.fit_prototypes",
                                     description="fit the pixel detector's per-category prototypes on rendered scenes")
    parser.add_argument("--count", type=int, default=300, help="scenes rendered per scenario")
    parser.add_argument("--output", default=str(PROTOTYPES_FILE),
                        help="where to write (default: pixel_prototypes.json beside the imported pixels.py)")
    args = parser.parse_args(argv)
    params = load_params()
    result: dict = {
        "about": "Pixel-detector prototypes fitted by `python -m lvdiffusor.jobs.fit_prototypes` on procedural "
        f"renders of the train prompts drawn with prompts seed {FIT_SEED}; features: {', '.join(FEATURES)}.",
        "features": list(FEATURES),
        "fit_seed": FIT_SEED,
        "scenarios": {},
        "edge_px": {},
        "edge_turned_px": {},
        "scene_seeds": {},
    }
    # One domain per scenario (the first of each in params): its renders fit that scenario's prototypes.
    scenarios = {}
    for name in params["domains"]:
        scenarios.setdefault(params["domains"][name]["scenario"], name)
    for name in scenarios.values():
        domain = load_domain(params, name)
        table, edge, edge_turned, seeds = fit_scenario(params, domain, args.count)
        result["scenarios"][domain.scenario] = table
        result["edge_px"][domain.scenario] = round(edge, 3)
        if edge_turned is not None:
            result["edge_turned_px"][domain.scenario] = round(edge_turned, 3)
        result["scene_seeds"][domain.scenario] = seeds
        print(f"fit {domain.scenario}: {len(seeds)} scenes, edge {edge:.2f} px (turned {edge_turned or edge:.2f}), "
              + ", ".join(f"{c} {v['n']}" for c, v in table.items()))
    write_json(args.output, result)
    print(f"wrote {args.output}")  # by default the package's own copy, wherever it was imported from
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
