"""The procedural text-to-image model: the embedded, honest stand-in for SDXL.

It is told what a text-to-image model is told, the prompt text and a seed, and nothing else:
`parse_prompt` reads the counts, the objects and the functional words; the layout comes from
a prior of tidy photos (`layout_prior`, from the photo conventions of conf/vlm/conventions/photos.yaml,
which read no functional rule); the picture is drawn by `draw.render`. It
makes the mistakes the paper observes of real VLMs, at the rates of conf/vlm/procedural.yaml:
an object missing or duplicated, an object nobody asked for, sloppy placement with overlaps
(and any yaw), an object turned askew, and above all a right-handed layout when a left-handed one
was asked for. It is not a
generative model of photos; it exists so that the whole pipeline, and the detector and the
LLM refinement after it, can be run and measured without weights or a GPU.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from lvdiffusor import geometry
from lvdiffusor.domains import Domain
from lvdiffusor.prompting import ParsedPrompt, parse_prompt
from lvdiffusor.scene import PixelFrame, SceneObject
from lvdiffusor.vlm import draw, layout_prior
from lvdiffusor.vlm.base import GeneratedImage, VlmError, VlmSetupError
from lvdiffusor.vlm.config import ErrorRates, PhotoConventions, ProceduralConfig, load_vlm_config

MISTAKES = ("missing_object", "duplicate_object", "unexpected_object", "ignore_handedness", "sloppy", "askew")


def imagine_layout(parsed: ParsedPrompt, domain: Domain, photos: PhotoConventions, rates: ErrorRates,
                   rng: np.random.Generator, turn_rng: np.random.Generator | None = None,
                   orientations: bool = True) -> tuple[list[SceneObject], tuple[str, ...]]:
    """Returns the objects the VLM draws for a parsed prompt, laid out by the photo conventions
    of the domain's scenario, and the mistakes it made.

    The yaws are drawn from `turn_rng` (None: a generator spawned from `rng`'s seed, which draws
    nothing from `rng`), so that turning objects leaves every other draw as it was; without
    `orientations` every object is upright and no yaw is drawn."""
    if turn_rng is None and orientations:
        turn_rng = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
    categories = [c for c, n in parsed.counts.items() for _ in range(n)]
    mistakes: list[str] = []
    # Every draw happens whether or not the mistake is made, so one rate does not shift the rest.
    u = rng.random(5)
    pick = rng.random(3)
    if u[0] < rates.missing_object and len(categories) > 1:
        categories.pop(int(pick[0] * len(categories)))
        mistakes.append("missing_object")
    if u[1] < rates.duplicate_object and categories:
        categories.append(categories[int(pick[1] * len(categories))])
        mistakes.append("duplicate_object")
    others = [c for c in domain.categories if c not in parsed.counts]
    if u[2] < rates.unexpected_object and others:
        categories.append(others[int(pick[2] * len(others))])
        mistakes.append("unexpected_object")
    hand = parsed.handedness or "right"
    if hand == "left" and u[3] < rates.ignore_handedness:
        hand = "right"
        mistakes.append("ignore_handedness")

    sizes = layout_prior.sample_sizes(categories, domain, rng)
    symmetry = {c: domain.symmetry(c) for c in domain.categories}
    tidy = layout_prior.tidy_layout(categories, sizes, photos, domain.ws, hand, rng, turn_rng, symmetry)
    xy = tidy.xy
    yaw = (_turned(categories, tidy.yaws(), u[4] < rates.sloppy, symmetry, rates, turn_rng, mistakes)
           if turn_rng is not None else tidy.yaws())
    fps = geometry.footprints(sizes, yaw)
    ws = domain.ws
    if u[4] < rates.sloppy:
        # Sloppy: scattered far from the prior, overlaps left as they fall.
        xy = ws.clip_centres(xy + rng.normal(0.0, rates.sloppy_scatter, xy.shape), fps)
        mistakes.append("sloppy")
    else:
        # Thin things (cutlery, pens) shift less sideways, so a tidy row keeps its order.
        std = np.stack([np.minimum(rates.jitter, 0.3 * fps[:, 0]), np.full(len(xy), rates.jitter)], axis=1)
        noise = rng.normal(0.0, 1.0, xy.shape) * std
        for i, base in _stacked_on(categories, xy, domain.stacking):
            noise[i] = noise[base]  # a cup moves with its saucer
        xy = xy + noise
        xy = layout_prior.relax_overlaps(xy, fps, categories, ws, domain.stacking, tidy.resting)
    objects = [SceneObject(c, float(s[0]), float(s[1]), float(p[0]), float(p[1]), yaw=float(t))
               for c, s, p, t in zip(categories, sizes, xy, yaw)]
    return objects, tuple(mistakes)


def _turned(categories: Sequence[str], yaw: np.ndarray, sloppy: bool, symmetry: Mapping[str, str],
            rates: ErrorRates, turn_rng: np.random.Generator, mistakes: list[str]) -> np.ndarray:
    """Returns the yaws after the VLM's turning mistakes: in a sloppy scene every object at any
    yaw; otherwise each one, with probability `askew`, turned by a magnitude from `askew_deg`
    either way. Round objects stay at 0. Every draw happens whether or not a mistake is made."""
    n = len(categories)
    u, magnitude = turn_rng.random(n), np.radians(turn_rng.uniform(*rates.askew_deg, n))
    sign, anywhere = turn_rng.choice([-1.0, 1.0], n), turn_rng.uniform(-np.pi, np.pi, n)
    turnable = np.array([symmetry.get(c, "none") != "full" for c in categories], dtype=bool)
    if sloppy:
        return np.where(turnable, anywhere, 0.0)
    askew = turnable & (u < rates.askew)
    if askew.any():
        mistakes.append("askew")
    out = np.where(askew, yaw + sign * magnitude, yaw)
    return np.array([float(geometry.fold_yaw(t, symmetry.get(c, "none"))) + 0.0 for c, t in zip(categories, out)])


def _stacked_on(categories: Sequence[str], xy: np.ndarray, stacking: Mapping[str, str]) -> list[tuple[int, int]]:
    """Returns (object, the nearest instance of what it stands on) pairs, e.g. cup -> saucer."""
    pairs = []
    for i, c in enumerate(categories):
        bases = [j for j, b in enumerate(categories) if b == stacking.get(c)]
        if bases:
            pairs.append((i, min(bases, key=lambda j: float(np.sum((xy[j] - xy[i]) ** 2)))))
    return pairs


class ProceduralVlm:
    """Parses each prompt, lays out a tidy scene with a VLM's mistakes and renders it."""

    name = "procedural"
    parallel = True  # each image a pure function of (prompt, seed): stage imagine may use worker processes

    def __init__(self, cfg: Mapping | ProceduralConfig, domain: Domain):
        cfg = load_vlm_config(cfg)
        self.domain = domain
        self.rates = cfg.errors
        if domain.scenario not in cfg.conventions:
            raise VlmSetupError(f"params.yaml vlm.conventions: no photo conventions for scenario {domain.scenario!r} "
                                f"(have {sorted(cfg.conventions)}); the procedural VLM needs them to lay out a scene")
        self.photos = cfg.conventions[domain.scenario]
        self.frame = PixelFrame(domain.ws, cfg.pixels_per_metre)
        self.noise_sigma = cfg.noise_sigma
        self.batch_size = cfg.batch_size
        self.orientations = cfg.orientations

    def generate(self, prompts: Sequence[str], seeds: Sequence[int]) -> list[GeneratedImage]:
        """Returns one image per prompt; the same prompt and seed give the same pixels."""
        if len(prompts) != len(seeds):
            raise VlmError(f"{len(prompts)} prompts but {len(seeds)} seeds")
        return [self.generate_one(p, s) for p, s in zip(prompts, seeds)]

    def generate_one(self, prompt: str, seed: int) -> GeneratedImage:
        """Returns the image of one prompt, with what was drawn and the mistakes made."""
        parsed = parse_prompt(prompt, self.domain)
        # Three streams: the layout, the paint, and the yaws (the first two as before yaws existed).
        layout_rng, paint_rng, turn_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(3))
        objects, mistakes = imagine_layout(parsed, self.domain, self.photos, self.rates, layout_rng,
                                           turn_rng if self.orientations else None, self.orientations)
        image = draw.render(objects, self.frame, self.domain.scenario, paint_rng, self.noise_sigma)
        return GeneratedImage(image, objects, mistakes)
