"""Prompts: sampling from the domain, the paper's template, parsing it back, seeds, the stage."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from lvdiffusor.data import PROMPTS_SCHEMA, read_table
from lvdiffusor.domains import load_domain
from lvdiffusor.prompting import (
    PromptError,
    build_prompt,
    count_phrase,
    make_prompts,
    parse_prompt,
    plural,
    sample_objects,
    scene_id,
    scene_seed,
    split_sizes,
)


def load_stage(name: str):
    """Returns the job module of stage `name` (stages/<name>.py calls its main)."""
    import importlib

    return importlib.import_module(f"lvdiffusor.jobs.{name}")


def test_plurals_and_count_words():
    assert [plural(n) for n in ("knife", "glass", "fork", "mouse", "book", "dish")] == [
        "knives", "glasses", "forks", "mouses", "books", "dishes"
    ]
    assert count_phrase(1, "knife") == "one knife"
    assert count_phrase(2, "knife") == "two knives"
    assert count_phrase(3, "glass") == "three glasses"
    with pytest.raises(PromptError, match="0"):
        count_phrase(0, "pen")


def test_prompt_matches_the_paper_template(dinner_left):
    counts = {"plate": 1, "fork": 1, "knife": 1, "spoon": 1, "glass": 1}
    text = build_prompt(counts, dinner_left, np.random.default_rng(0))
    assert text.startswith("Realistic photo of ")
    assert text.endswith(
        "dinner table place setting with one plate, one fork, one knife, one spoon, one glass, "
        "left-handed layout, top-down."
    )
    adjective = text[len("Realistic photo of "): text.index(" dinner table")]
    assert adjective in dinner_left.prompt.adjectives


def test_parse_hand_made_prompt(office):
    parsed = parse_prompt(
        "Realistic photo of a tidy office desk with one monitor, one keyboard, two pens, "
        "three books, right-handed layout, top-down.",
        office,
    )
    assert list(parsed.counts.items()) == [("monitor", 1), ("keyboard", 1), ("pen", 2), ("book", 3)]
    assert parsed.functional == ("right-handed layout", "top-down")
    assert parsed.handedness == "right"


def test_parse_rejects_unknown_objects_and_empty_prompts(dinner):
    with pytest.raises(PromptError, match="teapot"):
        parse_prompt("Realistic photo of a table with one plate, two teapots, top-down.", dinner)
    with pytest.raises(PromptError, match="with"):
        parse_prompt("A photo of a plate", dinner)
    with pytest.raises(PromptError, match="no objects"):
        parse_prompt("Realistic photo of a table with left-handed layout, top-down.", dinner)


def test_round_trip_every_domain(domains):
    for name, domain in domains.items():
        table = make_prompts(domain, seed=3)
        for row in table.head(200).itertuples():
            parsed = parse_prompt(row.prompt, domain)
            requested = json.loads(row.requested)
            assert list(parsed.counts.items()) == list(requested.items()), row.prompt
            assert parsed.handedness == domain.handedness
            assert domain.prompt.view in parsed.functional


def test_plural_words_appear_in_prompts(office):
    table = make_prompts(office, seed=0)
    two_pens = table[table["requested"].map(lambda r: json.loads(r).get("pen") == 2)]
    assert len(two_pens) > 0
    assert all("two pens" in p for p in two_pens["prompt"])


def test_sampling_respects_the_domain(domains):
    for domain in domains.values():
        rng = np.random.default_rng(1)
        seen = {c: 0 for c in domain.optional}
        n = 400
        for _ in range(n):
            counts = sample_objects(domain, rng)
            assert sum(counts.values()) <= domain.max_objects
            for c, k in domain.required.items():
                assert counts[c] == k
            for c, spec in domain.optional.items():
                assert counts.get(c, 0) <= spec.max_count
                seen[c] += c in counts
            assert set(counts) <= set(domain.required) | set(domain.optional) | set(domain.companions.values())
            for obj, comp in domain.companions.items():
                if obj in counts:
                    assert counts.get(comp, 0) >= counts[obj], counts
            assert list(counts)[: len(domain.required)] == list(domain.required)
        for c, spec in domain.optional.items():
            # Loose: max_objects may drop an optional object now and then.
            assert spec.p - 0.15 <= seen[c] / n <= spec.p + 0.1, (domain.name, c, seen[c] / n)


def test_max_objects_is_honoured_when_tight(params):
    from lvdiffusor.config import to_dict

    raw = to_dict(params)
    block = raw["domains"]["dinner_vanilla"]
    block["max_objects"] = 4
    for spec in block["optional"].values():
        spec["p"] = 1.0
    domain = load_domain(raw, "dinner_vanilla")
    rng = np.random.default_rng(0)
    for _ in range(50):
        counts = sample_objects(domain, rng)
        assert sum(counts.values()) == 4
        assert ("cup" in counts) <= ("saucer" in counts)


def test_seeds_are_deterministic_and_distinct(dinner):
    assert scene_seed(0, "dinner_vanilla", "train", 42) == scene_seed(0, "dinner_vanilla", "train", 42)
    seeds = {
        scene_seed(s, d, split, i)
        for s in (0, 1)
        for d in ("dinner_vanilla", "office_vanilla")
        for split in ("train", "val", "test")
        for i in range(50)
    }
    assert len(seeds) == 2 * 2 * 3 * 50
    assert all(0 <= s < 2**63 for s in seeds)
    a, b = make_prompts(dinner, 5), make_prompts(dinner, 5)
    assert a.equals(b)
    assert not make_prompts(dinner, 6)["prompt"].equals(a["prompt"])


def test_seeds_do_not_depend_on_the_python_process():
    code = "from lvdiffusor.prompting import scene_seed; print(scene_seed(0, 'office_vanilla', 'val', 7))"
    runs = {
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={"PYTHONHASHSEED": h}).stdout
        for h in ("1", "2")
    }
    assert runs == {f"{scene_seed(0, 'office_vanilla', 'val', 7)}\n"}


def test_split_sizes_and_ids(domains):
    for domain in domains.values():
        table = make_prompts(domain, 0)
        sizes = split_sizes(domain)
        for split, n in sizes.items():
            assert n == math.ceil(getattr(domain.sizes, split) * domain.sizes.oversample)
            assert (table["split"] == split).sum() == n
        assert table["scene_id"].is_unique
        assert scene_id(domain.name, "train", 42) == f"{domain.name}-train-00042"
        assert table["scene_id"].iloc[0] == f"{domain.name}-train-00000"


def test_prompts_stage_writes_the_table(tmp_path, smoke_params):
    from lvdiffusor.paths import Paths

    stage = load_stage("prompts")

    domain = load_domain(smoke_params, "office_lefthanded")
    paths = Paths(tmp_path, domain.name)
    metrics = stage.prompts(0, domain, paths)
    table = read_table(paths.prompts, PROMPTS_SCHEMA)
    assert len(table) == metrics["prompts"] == sum(split_sizes(domain).values())
    assert metrics["prompts_test"] == math.ceil(domain.sizes.test * domain.sizes.oversample)
    assert 3 <= metrics["mean_objects_per_prompt"] <= domain.max_objects
