"""Checks of a layout against a domain's functional rules (sides, handedness, stacking) and its
orientation rules (aligned, parallel, facing a hand).

Used by the dataset statistics, the evaluation (functional accuracy: the position rules, the
paper's score) and the reasoner's tests, so that "fork on the correct side of the plate" and
"knife parallel to the fork" mean one thing everywhere (`Rule.holds`).
"""

from __future__ import annotations

from lvdiffusor.domains import Domain
from lvdiffusor.scene import Scene, overlapping_pairs


def check_rules(scene: Scene, domain: Domain) -> dict[str, bool]:
    """Returns {rule label: holds} for every rule whose object and anchor are in the scene.

    Every instance of the object is checked against the first instance of the anchor; a rule
    holds when all instances keep it.
    """
    results: dict[str, bool] = {}
    for rule in domain.rules:
        anchors = scene.of_category(rule.anchor)
        objs = scene.of_category(rule.object)
        if not anchors or not objs:
            continue
        anchor = scene.objects[anchors[0]]
        results[rule.label()] = all(
            rule.holds(scene.objects[i], anchor, domain.handedness) for i in objs
        )
    return results


def check_orientation(scene: Scene, domain: Domain) -> dict[str, bool]:
    """Returns {rule label: holds} for every orientation rule whose object (and anchor, for
    parallel_to) is in the scene: every instance of the object, against the first instance of the
    anchor, within the rule's tolerance modulo the object's symmetry."""
    results: dict[str, bool] = {}
    for rule, objs, anchor in orientation_cases(scene, domain):
        sym = domain.symmetry(rule.object)
        results[rule.label()] = all(rule.holds(scene.objects[i], anchor, domain.handedness, sym) for i in objs)
    return results


def orientation_cases(scene: Scene, domain: Domain):
    """Yields (rule, indices of its object, the anchor object or None) for every orientation rule
    that applies to the scene."""
    for rule in domain.orientation_rules:
        objs = scene.of_category(rule.object)
        if not objs:
            continue
        anchor = None
        if rule.anchor is not None:
            anchors = scene.of_category(rule.anchor)
            if not anchors:
                continue
            anchor = scene.objects[anchors[0]]
        yield rule, objs, anchor


def is_functional(scene: Scene, domain: Domain) -> bool:
    """Returns whether every applicable rule holds."""
    return all(check_rules(scene, domain).values())


def has_collision(scene: Scene, domain: Domain) -> bool:
    """Returns whether two boxes overlap, other than an intended stacking pair."""
    return bool(overlapping_pairs(scene.objects, domain.stacking))


def out_of_workspace(scene: Scene, domain: Domain) -> bool:
    """Returns whether some object's box leaves the workspace."""
    ws = domain.ws
    return not all(ws.contains(o) for o in scene.objects)
