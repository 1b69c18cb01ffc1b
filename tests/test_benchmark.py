"""The hand-made benchmark layouts (benchmarks/): valid goals of their domains, varied beyond
what the prompt sampler asks for, honest about where they leave the project's rules, and not
layouts that the project's own generators make."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from lvdiffusor.cli import main
from lvdiffusor.diffusion.synthetic import synthetic_scene, synthetic_scenes
from lvdiffusor.evaluation.benchmark import BenchmarkError, load_benchmark
from lvdiffusor.evaluation.metrics import coverage_score
from lvdiffusor.functional import check_rules
from lvdiffusor.paths import Paths
from lvdiffusor.placement import canonical_layout, place
from lvdiffusor.scene import Scene
from lvdiffusor.vlm.layout_prior import tidy_layout

# Every domain with a hand-made benchmark file.
DOMAIN_NAMES = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "benchmarks").glob("*.json"))


MIN_SCENES = 30
MIN_MULTISETS = 20
# A benchmark layout this close to a generated one (per-object RMS after matching same-category
# objects) would be the generator's output, not an independent layout.
SAME_LAYOUT_RMS_M = 0.005
SEEDS = range(8)
DEPARTS = "Departs from the project's rules"
# A left-handed scene this close to a right-handed one mirrored is that scene's mirror.
MIRROR_RMS_M = 0.01


@pytest.fixture(scope="module")
def benchmarks(root, domains):
    return {name: load_benchmark(Paths(root, name).benchmark, domains[name]) for name in DOMAIN_NAMES}


def _rms(scene: Scene, layouts: list[np.ndarray]) -> float:
    """Returns the per-object RMS distance (m) from `scene` to the nearest of `layouts`."""
    return float(np.sqrt(coverage_score(scene, np.stack(layouts)) / len(scene)))


def _generated(scene: Scene, domain, photos) -> list[np.ndarray]:
    """Returns layouts the project's generators make for the scene's objects and sizes: the
    reasoner's canonical and optimised layouts, the VLM's tidy prior (raw and as the reasoner
    repairs it) and the synthetic rule-keeping layouts, over several seeds."""
    cats, sizes = scene.categories, scene.sizes()
    out = [canonical_layout(domain, cats, sizes)]
    optimised, _ = place(domain, cats, sizes, None)
    out += [optimised] if optimised is not None else []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        prior = tidy_layout(cats, sizes, photos[domain.scenario], domain.ws, domain.handedness, rng).xy
        repaired, _ = place(domain, cats, sizes, prior)
        out += [prior] + ([repaired] if repaired is not None else [])
        out.append(synthetic_scene(domain, rng, "gen", cats).positions())
    return out


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_every_domain_has_enough_numbered_scenes(benchmarks, name):
    scenes = benchmarks[name]
    assert len(scenes) >= MIN_SCENES
    ids = [s.id for s in scenes]
    assert len(set(ids)) == len(ids)
    assert ids == [f"bench-{name}-{k:02d}" for k in range(1, len(ids) + 1)]
    assert all(s.meta["source"] == "benchmark" and s.meta["note"] for s in scenes)


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_object_sets_vary_beyond_the_prompt_sampler(benchmarks, domains, name):
    domain, scenes = domains[name], benchmarks[name]
    multisets = Counter(tuple(sorted(s.categories)) for s in scenes)
    assert len(multisets) >= MIN_MULTISETS
    assert max(len(s) for s in scenes) == domain.max_objects
    # The sampler asks for exactly the required counts and at most max_count of each optional.
    most = {**domain.required, **{c: o.max_count for c, o in domain.optional.items()}}
    most.update({c: most.get(c, 0) + most.get(o, 0) for o, c in domain.companions.items()})

    def unsampled(scene: Scene) -> bool:
        counts = Counter(scene.categories)
        missing = any(counts[c] < n for c, n in domain.required.items())
        return missing or any(n > most.get(c, 0) for c, n in counts.items())

    assert sum(unsampled(s) for s in scenes) >= 4


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_every_size_range_is_used_to_both_ends(benchmarks, domains, name):
    domain, scenes = domains[name], benchmarks[name]
    for category, spec in domain.vocabulary.items():
        objs = [o for s in scenes for o in s.objects if o.category == category]
        assert objs, f"{category} never appears"
        for field, (lo, hi) in (("width", spec.width), ("height", spec.height)):
            values = [getattr(o, field) for o in objs]
            assert min(values) == pytest.approx(lo) and max(values) == pytest.approx(hi), (category, field)


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_a_scene_breaks_the_rules_exactly_when_its_note_says_so(benchmarks, domains, name):
    domain = domains[name]
    for scene in benchmarks[name]:
        broken = [label for label, holds in check_rules(scene, domain).items() if not holds]
        assert bool(broken) == (DEPARTS in scene.meta["note"]), (scene.id, broken)


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_every_cup_and_mug_turns_its_handle_to_the_dominant_hand(root, benchmarks, domains, name):
    """A left-hander's cup is the right-hander's mirrored, handle to the left (yaw pi): the files
    predate the yaw and had every handle at yaw 0, the right hand's, which the val study of issue
    31 showed as a 180-degree error on every left-handed mug."""
    from lvdiffusor.evaluation.benchmark import load_val
    from lvdiffusor.functional import orientation_cases

    domain = domains[name]
    val = load_val(Paths(root, name).val_set, domain)
    checked = 0
    for scene in [*benchmarks[name], *val]:
        for rule, objs, anchor in orientation_cases(scene, domain):
            if rule.kind == "faces":
                for i in objs:
                    checked += 1
                    assert rule.holds(scene.objects[i], anchor, domain.handedness, domain.symmetry(rule.object)), \
                        (scene.id, i, scene.objects[i].yaw)
    assert checked >= 8


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_no_benchmark_layout_equals_a_generated_one(benchmarks, domains, photos, name):
    domain = domains[name]
    nearest = {s.id: _rms(s, _generated(s, domain, photos)) for s in benchmarks[name]}
    close = {sid: round(d, 4) for sid, d in nearest.items() if d < SAME_LAYOUT_RMS_M}
    assert not close


def test_the_generated_comparison_can_fail(benchmarks, domains, photos):
    # A benchmark scene replaced by the VLM prior's layout, off by 2 mm, must be caught.
    domain = domains["dinner_vanilla"]
    scene = benchmarks["dinner_vanilla"][0]
    prior = tidy_layout(scene.categories, scene.sizes(), photos[domain.scenario], domain.ws, domain.handedness,
                        np.random.default_rng(SEEDS[0])).xy
    copied = scene.with_positions(prior + 0.002)
    assert _rms(copied, _generated(copied, domain, photos)) < SAME_LAYOUT_RMS_M


def _aligned(xy: np.ndarray, source: Scene, target: Scene) -> np.ndarray:
    """Returns `source`'s positions `xy` reordered category by category into `target`'s order."""
    out = np.empty((len(target), 2))
    for category in set(target.categories):
        out[target.of_category(category)] = xy[source.of_category(category)]
    return out


@pytest.mark.parametrize("scenario", ["dinner", "office"])
def test_left_handed_scenes_are_mostly_fresh_not_mirrors(benchmarks, scenario):
    # Mirroring is what the guides ask for some settings; such a scene names the one it mirrors.
    right = benchmarks[f"{scenario}_vanilla"]
    mirrors = 0
    for scene in benchmarks[f"{scenario}_lefthanded"]:
        near = [s.id for s in right if sorted(s.categories) == sorted(scene.categories)
                and _rms(scene, [_aligned(s.positions() * [-1.0, 1.0], s, scene)]) < MIRROR_RMS_M]
        if near:
            mirrors += 1
            assert f"Mirror of {near[0]}" in scene.meta["note"], scene.id
        else:
            assert "Mirror of" not in scene.meta["note"], scene.id
    assert 0 < mirrors <= len(right) // 4


def _bad_file(root, tmp_path, name: str, edit) -> tuple:
    doc = json.loads(Paths(root, name).benchmark.read_text())
    edit(doc["scenes"][1])
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(doc))
    return path, doc["scenes"][1]["id"]


def _set(key, value, index=2):
    def edit(scene):
        scene["objects"][index][key] = value
    return edit


def _grow(scene):
    scene["objects"] += [dict(scene["objects"][0])] * 9


@pytest.mark.parametrize(
    "edit, message",
    [
        (_set("category", "teapot"), "object 2 (teapot): category 'teapot' is not in the vocabulary"),
        (_set("width", 0.5), "object 2 (knife): width 0.5 is outside the vocabulary's range"),
        (_set("x", 0.445), "object 2 (knife): box x"),
        (_set("x", None), "object 2 (knife): missing field 'x' or 'y'"),
        (_set("x", -0.164), "objects 1 (fork) and 2 (knife) overlap"),
        (_grow, "objects, dinner_vanilla allows at most 8"),
        (lambda s: s.pop("note"), "missing field 'note'"),
        (lambda s: s.update(id="s00017"), "id must start with 'bench-dinner_vanilla-'"),
    ],
)
def test_a_bad_scene_is_one_error_naming_file_scene_and_object(root, tmp_path, domains, edit, message):
    path, sid = _bad_file(root, tmp_path, "dinner_vanilla", edit)
    with pytest.raises(BenchmarkError) as err:
        load_benchmark(path, domains["dinner_vanilla"])
    text = str(err.value)
    assert "\n" not in text and str(path) in text and f"scene {sid}: " in text and message in text


def test_a_cup_may_stand_on_its_saucer_but_not_on_the_plate(root, tmp_path, domains, benchmarks):
    # The files load with every cup overlapping its saucer; the same cup on the plate is refused.
    domain = domains["dinner_vanilla"]
    k, scene = next((k, s) for k, s in enumerate(benchmarks["dinner_vanilla"]) if "cup" in s.categories)
    plate = scene.objects[scene.of_category("plate")[0]]
    doc = json.loads(Paths(root, domain.name).benchmark.read_text())
    doc["scenes"][k]["objects"][scene.of_category("cup")[0]].update(x=plate.x, y=plate.y)
    path = tmp_path / "cup.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(BenchmarkError, match=rf"{scene.id}: objects \d+ \(plate\) and \d+ \(cup\) overlap"):
        load_benchmark(path, domain)


def test_generated_scenes_or_another_domains_file_are_refused(root, tmp_path, domains):
    domain = domains["office_vanilla"]
    generated = [{"id": s.id, "note": "synthetic", "objects": [
        {"category": o.category, "width": o.width, "height": o.height, "x": o.x, "y": o.y} for o in s.objects]}
        for s in synthetic_scenes(domain, 3)]
    path = tmp_path / "generated.json"
    path.write_text(json.dumps({"scenes": generated}))
    with pytest.raises(BenchmarkError, match="not a benchmark scene of office_vanilla"):
        load_benchmark(path, domain)
    with pytest.raises(BenchmarkError, match="not a benchmark scene of office_vanilla"):
        load_benchmark(Paths(root, "office_lefthanded").benchmark, domain)


def test_lvd_render_draws_a_benchmark_file_as_it_is(root, tmp_path, capsys, benchmarks):
    out = tmp_path / "bench.png"
    rc = main(["render", "--domain", "dinner_lefthanded", "--input",
               str(Paths(root, "dinner_lefthanded").benchmark), "--output", str(out)])
    assert rc == 0 and out.stat().st_size > 10_000
    assert f"{len(benchmarks['dinner_lefthanded'])} layout(s)" in capsys.readouterr().out
