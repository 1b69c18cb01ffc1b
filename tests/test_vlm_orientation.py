"""The procedural VLM's orientations (issue 30, imagine): each mode's photo yaw with its spread,
the mirror of a left-handed photo, the mistakes (an object askew, a sloppy scene at any yaw),
round objects upright, and yaws drawn from their own stream so that no other draw moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_vlm import no_mistakes, sample

from lvdiffusor.geometry import angular_distance
from lvdiffusor.prompting import parse_prompt
from lvdiffusor.scene import overlapping_pairs
from lvdiffusor.vlm.layout_prior import mirror_yaws
from lvdiffusor.vlm.procedural import imagine_layout

DEG = math.pi / 180.0


def _layouts(domain, photos, rates, n=60, turn_seed=None):
    out = []
    for row in sample(domain, n).itertuples():
        turn = None if turn_seed is None else np.random.default_rng([turn_seed, row.seed])
        objects, mistakes = imagine_layout(parse_prompt(row.prompt, domain), domain, photos[domain.scenario], rates,
                                           np.random.default_rng(row.seed), turn)
        out.append((objects, mistakes))
    return out


def test_tidy_photos_lie_as_their_conventions_say(domains, photos):
    dinner, office = domains["dinner_vanilla"], domains["office_vanilla"]
    cutlery, cups, round_ = [], [], []
    for objects, _ in _layouts(dinner, photos, no_mistakes()):
        for o in objects:
            if o.category in ("fork", "knife"):
                cutlery.append(o.yaw)
            elif o.category == "cup":
                cups.append(o.yaw)
            elif dinner.symmetry(o.category) == "full":
                round_.append(o.yaw)
    assert np.max(np.abs(cutlery)) < 12 * DEG and np.std(cutlery) > 0.5 * DEG  # along the line of sight, not exactly
    assert np.median(cups) == pytest.approx(-30 * DEG, abs=8 * DEG)  # the handle towards 4 o'clock
    assert set(round_) == {0.0}
    keyboards = [o.yaw for objects, _ in _layouts(office, photos, no_mistakes()) for o in objects
                 if o.category in ("keyboard", "monitor")]
    assert np.max(np.abs(keyboards)) < 8 * DEG


def test_a_left_handed_photo_mirrors_the_yaws(domains, photos):
    left = domains["dinner_lefthanded"]
    cups = [o.yaw for objects, _ in _layouts(left, photos, no_mistakes()) for o in objects if o.category == "cup"]
    assert cups and all(math.cos(y) < 0 for y in cups)  # the handles point left
    assert mirror_yaws(np.array([0.0, 0.3, -30 * DEG]), ["pi", "pi", "none"]) == pytest.approx([0.0, -0.3, -150 * DEG])


def test_the_turning_mistakes_come_at_their_rates(domains, photos):
    dinner = domains["dinner_vanilla"]
    tidy = _layouts(dinner, photos, no_mistakes(), turn_seed=1)
    askew = _layouts(dinner, photos, no_mistakes(askew=1.0), turn_seed=1)
    for (a, _), (b, mistakes) in zip(tidy, askew):
        assert "askew" in mistakes
        # Turning changes no other draw: the same objects, the same sizes.
        assert [(o.category, o.width, o.height) for o in a] == [(o.category, o.width, o.height) for o in b]
        for oa, ob in zip(a, b):
            sym = dinner.symmetry(oa.category)
            turn = float(angular_distance(oa.yaw, ob.yaw, sym)) / DEG
            if sym == "full":
                assert ob.yaw == 0.0
            elif sym == "none":
                assert 12 - 1e-6 <= turn <= 40 + 1e-6
            else:  # a half turn is the same box: a turn of 12-40 degrees stays one
                assert 12 - 1e-6 <= turn <= 40 + 1e-6
    sloppy = _layouts(dinner, photos, no_mistakes(sloppy=1.0), turn_seed=1)
    forks = [o.yaw for objects, _ in sloppy for o in objects if o.category == "fork"]
    assert np.std(forks) > 0.6  # any yaw: uniform on [-pi/2, pi/2) has std 0.91
    mistakes = [m for _, ms in _layouts(dinner, photos, no_mistakes(askew=0.05), n=200) for m in ms]
    assert 0.1 < mistakes.count("askew") / 200 < 0.5  # about 1 - 0.95 ** (objects per scene)


# What tidy photos lay on each other on purpose (the conventions' `resting` modes).
RESTING = {("fork", "napkin"), ("bowl", "plate"), ("notebook", "pen")}


def test_tidy_photos_keep_their_turned_boxes_apart(domains, photos):
    for domain in (domains["dinner_vanilla"], domains["office_lefthanded"]):
        hits = 0
        for objects, _ in _layouts(domain, photos, no_mistakes(askew=0.3), turn_seed=1):
            pairs = overlapping_pairs(objects, domain.stacking)
            hits += any(tuple(sorted((objects[i].category, objects[j].category))) not in RESTING for i, j in pairs)
        assert hits / 60 <= 0.15, (domain.name, hits)


def test_the_orientations_switch(params, dinner_left):
    from lvdiffusor.config import to_dict
    from lvdiffusor.vlm import make_vlm
    from test_vlm import DINNER_PROMPT

    cfg = to_dict(params.vlm)
    upright = make_vlm({**cfg, "orientations": False}, dinner_left).generate([DINNER_PROMPT] * 8, list(range(8)))
    turned = make_vlm({**cfg, "orientations": True}, dinner_left).generate([DINNER_PROMPT] * 8, list(range(8)))
    assert all(o.yaw == 0.0 for g in upright for o in g.truth)
    assert sum(o.yaw != 0.0 for g in turned for o in g.truth) > 8
    # Upright, the VLM draws what it drew before yaws existed: the layout without a turn stream.
    parsed_objects = [g.truth for g in upright]
    assert [[(o.category, o.width, o.height) for o in t] for t in parsed_objects] == \
        [[(o.category, o.width, o.height) for o in g.truth] for g in turned]
