"""Oriented boxes (lvdiffusor.geometry): yaw distances modulo symmetry, the separating-axis test,
exact overlap areas (shapely, and torch for the guidance) and containment; at yaw 0 every result
is the axis-aligned one."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lvdiffusor import geometry as g
from lvdiffusor.scene import Scene, SceneObject, Workspace, overlap_area


def random_pairs(n: int, seed: int, yaw: bool = True):
    rng = np.random.default_rng(seed)
    xa, xb = rng.uniform(-0.2, 0.2, (n, 2)), rng.uniform(-0.2, 0.2, (n, 2))
    sa, sb = rng.uniform(0.01, 0.3, (n, 2)), rng.uniform(0.01, 0.3, (n, 2))
    ya = rng.uniform(-math.pi, math.pi, n) if yaw else np.zeros(n)
    yb = rng.uniform(-math.pi, math.pi, n) if yaw else np.zeros(n)
    return xa, sa, ya, xb, sb, yb


@pytest.mark.parametrize("symmetry,a,b,expected", [
    ("none", 0.1, -0.1, 0.2), ("none", math.pi - 0.1, -math.pi + 0.1, 0.2), ("none", 0.0, math.pi, math.pi),
    ("pi", 0.0, math.pi, 0.0), ("pi", 0.1, math.pi - 0.1, 0.2), ("pi", 0.0, math.pi / 2, math.pi / 2),
    ("full", 0.3, 2.0, 0.0),
])
def test_angular_distance_honours_the_symmetry(symmetry, a, b, expected):
    assert float(g.angular_distance(a, b, symmetry)) == pytest.approx(expected, abs=1e-12)
    assert float(g.angular_distance(b, a, symmetry)) == pytest.approx(expected, abs=1e-12)


def test_fold_yaw_maps_each_yaw_into_its_symmetrys_range():
    yaw = np.linspace(-10, 10, 401)
    for symmetry, half in (("none", math.pi), ("pi", math.pi / 2)):
        folded = g.fold_yaw(yaw, symmetry)
        assert np.all((folded >= -half) & (folded < half))
        assert np.allclose(g.angular_distance(folded, yaw, symmetry), 0.0, atol=1e-9)
    assert np.all(g.fold_yaw(yaw, "full") == 0.0)
    with pytest.raises(ValueError, match="symmetry 'round'"):
        g.angular_distance(0.0, 1.0, "round")


def test_corners_at_yaw_zero_are_the_box_bounds_and_turn_with_the_yaw():
    c = g.corners([[0.1, 0.2]], [[0.4, 0.2]], [0.0])[0]
    assert np.allclose(c, [[-0.1, 0.1], [0.3, 0.1], [0.3, 0.3], [-0.1, 0.3]])
    turned = g.corners([[0.0, 0.0]], [[0.4, 0.2]], [math.pi / 2])[0]
    assert np.allclose(turned, [[0.1, -0.2], [0.1, 0.2], [-0.1, 0.2], [-0.1, -0.2]])
    assert np.allclose(g.aabb_half_extents([[0.4, 0.2]], [math.pi / 2]), [[0.1, 0.2]])
    assert np.allclose(g.aabb_half_extents([[0.4, 0.2]], [math.pi / 4]), [[0.3 / math.sqrt(2)] * 2])


def test_at_yaw_zero_the_overlap_area_is_the_axis_aligned_one_to_the_bit():
    xa, sa, ya, xb, sb, yb = random_pairs(500, 0, yaw=False)
    area = g.overlap_area(xa, sa, ya, xb, sb, yb)
    old = [overlap_area(SceneObject("a", *s1, *p1), SceneObject("b", *s2, *p2)) for p1, s1, p2, s2 in zip(xa, sa, xb, sb)]
    assert area.tolist() == old
    assert (area > 0).sum() > 100  # the pairs do overlap often enough to mean something


def test_the_exact_area_matches_a_monte_carlo_estimate():
    xa, sa, ya, xb, sb, yb = random_pairs(20, 1)
    area = g.overlap_area(xa, sa, ya, xb, sb, yb)
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.5, 0.5, (200_000, 2))
    for i in range(20):
        def within(xy, s, y):
            local = (pts - xy) @ np.array([[math.cos(y), -math.sin(y)], [math.sin(y), math.cos(y)]])
            return (np.abs(local[:, 0]) <= s[0] / 2) & (np.abs(local[:, 1]) <= s[1] / 2)
        estimate = (within(xa[i], sa[i], ya[i]) & within(xb[i], sb[i], yb[i])).mean()
        assert area[i] == pytest.approx(estimate, abs=4e-4)


def test_the_separating_axis_test_agrees_with_the_exact_area():
    xa, sa, ya, xb, sb, yb = random_pairs(4000, 3)
    area = g.overlap_area(xa, sa, ya, xb, sb, yb)
    hit = g.overlaps(xa, sa, ya, xb, sb, yb)
    clear = (area > 1e-9) | (area == 0.0)  # not the grazing contacts, whose area rounds either way
    assert np.array_equal(hit[clear], area[clear] > 0)
    assert 500 < hit.sum() < 3500


def test_torch_overlap_area_matches_shapely_on_random_pairs():
    xa, sa, ya, xb, sb, yb = random_pairs(4000, 4)
    exact = g.overlap_area(xa, sa, ya, xb, sb, yb)
    t = [torch.tensor(v, dtype=torch.float64) for v in (xa, sa, ya, xb, sb, yb)]
    area = g.overlap_area_torch(*t).numpy()
    assert np.allclose(area, exact, rtol=1e-9, atol=1e-12)
    # Containment, identical boxes and boxes apart.
    same = g.overlap_area_torch(t[0], t[1], t[2], t[0], t[1], t[2]).numpy()
    assert np.allclose(same, sa.prod(axis=1), rtol=1e-9)
    apart = g.overlap_area_torch(t[0], t[1], t[2], t[0] + 10.0, t[1], t[2]).numpy()
    assert np.all(apart == 0.0)
    small = torch.tensor(sa * 0.1)
    inner = g.overlap_area_torch(t[0], t[1], t[2], t[0], small, t[2]).numpy()
    assert np.allclose(inner, (sa * 0.1).prod(axis=1), rtol=1e-9)


def test_torch_overlap_area_has_the_gradient_of_the_area():
    xa, sa, ya, xb, sb, yb = random_pairs(200, 5)
    exact = g.overlap_area(xa, sa, ya, xb, sb, yb)
    pick = exact > 1e-4
    t = [torch.tensor(v[pick], dtype=torch.float64) for v in (xa, sa, ya, xb, sb, yb)]
    t[0].requires_grad_(True)
    t[5].requires_grad_(True)
    g.overlap_area_torch(*t).sum().backward()
    h = 1e-6
    for k, col in ((0, 0), (0, 1), (5, None)):
        plus = [v.detach().clone() for v in t]
        minus = [v.detach().clone() for v in t]
        if col is None:
            plus[k] += h
            minus[k] -= h
            grad = t[k].grad
        else:
            plus[k][:, col] += h
            minus[k][:, col] -= h
            grad = t[k].grad[:, col]
        numeric = (g.overlap_area_torch(*plus) - g.overlap_area_torch(*minus)) / (2 * h)
        assert torch.isfinite(grad).all()
        assert torch.allclose(grad, numeric, atol=1e-6)


def test_containment_in_the_workspace_turns_with_the_box():
    ws = Workspace(1.0, 0.6)
    rng = np.random.default_rng(6)
    xy, size = rng.uniform(-0.5, 0.5, (300, 2)), rng.uniform(0.02, 0.4, (300, 2))
    aligned = g.inside(xy, size, 0.0, ws.half_extent)
    assert aligned.tolist() == [ws.contains(SceneObject("a", *s, *p)) for p, s in zip(xy, size)]
    # A 0.5 x 0.1 box at the centre fits the 0.6 deep workspace turned a quarter, not a 0.7 one.
    assert g.inside([[0.0, 0.0]], [[0.5, 0.1]], math.pi / 2, ws.half_extent).all()
    assert not g.inside([[0.0, 0.0]], [[0.7, 0.1]], math.pi / 2, ws.half_extent).any()
    assert g.inside([[0.0, 0.0]], [[0.7, 0.1]], 0.0, ws.half_extent).all()


# ----------------------------------------------------------------------------- the yaw contract


def test_a_scene_file_without_yaw_reads_as_yaw_zero_and_one_with_yaw_keeps_it(tmp_path):
    import json

    from lvdiffusor.scenefile import InputError, read_scenes

    path = tmp_path / "scenes.json"
    path.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [
        {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": 0.0},
        {"category": "knife", "width": 0.02, "height": 0.21, "x": 0.2, "y": 0.0, "yaw": 0.5}]}]}))
    (scene,) = read_scenes(path)
    assert scene.yaws().tolist() == [0.0, 0.5]
    path.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [
        {"category": "plate", "width": 0.26, "height": 0.26, "yaw": "north"}]}]}))
    with pytest.raises(InputError, match=r"scene s1: object 0: field 'yaw' must be a finite number"):
        read_scenes(path)


def test_a_layout_table_written_before_yaw_reads_with_yaw_zero(tmp_path):
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    from lvdiffusor.data import LAYOUT_SCHEMA, frame_to_scenes, read_table, scenes_to_frame

    scenes = [Scene("s1", [SceneObject("plate", 0.26, 0.26, 0.0, 0.0), SceneObject("knife", 0.02, 0.21, 0.2, 0.0, yaw=0.25)])]
    df = scenes_to_frame(scenes, "dinner_vanilla", "train")
    assert df["yaw"].tolist() == [0.0, 0.25]
    old = {k: v for k, v in LAYOUT_SCHEMA.items() if k != "yaw"}
    table = pa.Table.from_pandas(df[list(old)], schema=pa.schema(list(old.items())), preserve_index=False)
    pq.write_table(table, tmp_path / "old.parquet")
    back = read_table(tmp_path / "old.parquet", LAYOUT_SCHEMA)
    assert back["yaw"].dtype == np.float32 and back["yaw"].tolist() == [0.0, 0.0]
    assert frame_to_scenes(back)[0].yaws().tolist() == [0.0, 0.0]
    assert isinstance(back, pd.DataFrame) and np.allclose(back["x"], df["x"])


def test_every_category_declares_its_symmetry(params):
    from lvdiffusor.domains import DomainError, load_domain

    dinner = load_domain(params, "dinner_vanilla")
    office = load_domain(params, "office_vanilla")
    assert (dinner.symmetry("plate"), dinner.symmetry("knife"), dinner.symmetry("cup")) == ("full", "pi", "none")
    assert (office.symmetry("keyboard"), office.symmetry("mug")) == ("pi", "none")
    from omegaconf import OmegaConf

    broken = OmegaConf.to_container(params, resolve=True)
    del broken["domains"]["dinner_vanilla"]["vocabulary"]["fork"]["symmetry"]
    with pytest.raises(DomainError, match=r"vocabulary\.fork\.symmetry"):
        load_domain(broken, "dinner_vanilla")


def test_turned_objects_collide_and_leave_the_workspace_as_their_boxes_do(dinner):
    from lvdiffusor.functional import has_collision, out_of_workspace

    # A knife 0.12 m right of a fork: apart upright, crossing it when both lie flat along x.
    fork, knife = SceneObject("fork", 0.03, 0.18, 0.0, 0.0), SceneObject("knife", 0.02, 0.21, 0.12, 0.0)
    assert not has_collision(Scene("a", [fork, knife]), dinner)
    assert has_collision(Scene("b", [fork.turned(math.pi / 2), knife.turned(math.pi / 2)]), dinner)
    # A knife along y fits at the table's near edge; turned a quarter it still does, at 45 degrees not.
    half_y = dinner.ws.height / 2
    edge = SceneObject("knife", 0.02, 0.21, 0.0, -half_y + 0.106)
    assert not out_of_workspace(Scene("c", [edge]), dinner)
    assert not out_of_workspace(Scene("d", [edge.turned(math.pi / 2)]), dinner)
    assert out_of_workspace(Scene("e", [edge.moved(0.0, -half_y + 0.02).turned(0.0)]), dinner)
    assert out_of_workspace(Scene("f", [edge.moved(0.0, -half_y + 0.06).turned(math.pi / 4)]), dinner)


def test_the_min_area_rectangle_of_a_turned_box_is_that_box():
    rng = np.random.default_rng(7)
    for _ in range(50):
        xy, size, yaw = rng.uniform(-1, 1, 2), rng.uniform(0.1, 1.0, 2), rng.uniform(-math.pi, math.pi)
        c = g.corners([xy], [size], [yaw])[0]
        inner = xy + (rng.uniform(-0.5, 0.5, (40, 2)) * size) @ np.array(
            [[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]])
        centre, ext, angle = g.min_area_rect(np.concatenate([c, inner]))
        assert np.allclose(centre, xy, atol=1e-9)
        assert -math.pi / 4 < angle <= math.pi / 4
        # The same rectangle: extents in some order, the angle a quarter turn away at most.
        k = round((yaw - angle) / (math.pi / 2))
        assert abs(yaw - angle - k * math.pi / 2) < 1e-9
        assert np.allclose(sorted(ext), sorted(size), atol=1e-9)
        assert np.allclose(ext, size if k % 2 == 0 else size[::-1], atol=1e-9)
    # Pixel corners of an upright 5 x 3 box, and of a square: angle 0, the box itself.
    u, v = np.meshgrid(np.arange(6), np.arange(4))
    centre, ext, angle = g.min_area_rect(np.stack([u.ravel(), v.ravel()], axis=1))
    assert angle == 0.0 and np.allclose(ext, [5, 3]) and np.allclose(centre, [2.5, 1.5])
    assert g.min_area_rect([[0, 0], [1, 0], [1, 1], [0, 1]])[2] == 0.0


def test_overlapping_pairs_of_a_scene_at_once_equal_its_pairs_one_by_one():
    """scene.overlapping_pairs computes every pair's area in one pass (shapely once for the turned
    ones): the pairs it finds are those overlap_area finds pair by pair, on scenes of upright,
    half-turned and turned boxes, touching, apart and on top of each other, stacking pairs exempt."""
    from lvdiffusor.scene import SceneObject, overlap_area, overlapping_pairs

    rng = np.random.default_rng(9)
    allowed = {"cup": "saucer"}
    cats = ["plate", "cup", "saucer", "fork", "knife"]
    found = 0
    for _ in range(300):
        objs = []
        for _ in range(int(rng.integers(0, 9))):
            yaw = float(rng.choice([0.0, 0.0, math.pi, math.pi / 2, rng.uniform(-math.pi, math.pi)]))
            w, h = rng.uniform(0.02, 0.3, 2)
            x, y = np.round(rng.uniform(-0.3, 0.3, 2), 2)  # on a grid: boxes that touch exactly
            objs.append(SceneObject(str(rng.choice(cats)), float(w), float(h), float(x), float(y), yaw=yaw))
        one_by_one = [(i, j) for i in range(len(objs)) for j in range(i + 1, len(objs))
                      if allowed.get(objs[i].category) != objs[j].category
                      and allowed.get(objs[j].category) != objs[i].category
                      and overlap_area(objs[i], objs[j]) > 1e-5]
        assert overlapping_pairs(objs, allowed) == one_by_one
        found += len(one_by_one)
    assert found > 300  # the scenes overlap often enough to tell
