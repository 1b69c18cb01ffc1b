"""The pixel detector on rendered scenes of each domain, against what the renderer drew
(targets: recall and category accuracy >= 0.9 on objects that overlap no other), and the
detect stage end to end on a temporary tree with a truncated PNG."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from lvdiffusor.config import to_dict
from lvdiffusor.detect import make_detector, score_scenes
from lvdiffusor.detect.base import DetectorError
from lvdiffusor.detect.pixels import PixelDetector, load_prototypes
from lvdiffusor.jobs.detect import load_image
from lvdiffusor.prompting import make_prompts
from lvdiffusor.vlm import make_vlm

SCENES = 40  # per domain; the prompts seed 0 is the pipeline's, disjoint from the fit's


def _render(params, domains, **vlm) -> dict:
    out = {}
    for name, domain in domains.items():
        prompts = make_prompts(domain, 0).head(SCENES)
        vlm_cfg = {**to_dict(params.vlm), **vlm}
        out[name] = (prompts, make_vlm(vlm_cfg, domain).generate(prompts["prompt"].tolist(), prompts["seed"].tolist()))
    return out


@pytest.fixture(scope="module")
def rendered(params, domains):
    """The pipeline's photos (params.yaml's VLM: objects drawn at their yaws)."""
    return _render(params, domains)


@pytest.fixture(scope="module")
def rendered_upright(params, domains):
    """The same prompts drawn with every object upright (vlm.orientations false)."""
    return _render(params, domains, orientations=False)


def test_test_scenes_are_disjoint_from_the_fitted_ones(rendered, domains):
    fitted = load_prototypes()["scene_seeds"]
    for name, (prompts, _) in rendered.items():
        assert set(prompts["seed"]).isdisjoint(fitted[domains[name].scenario])


@pytest.mark.parametrize("name", ["dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded"])
def test_detector_meets_its_targets_on_rendered_scenes(name, rendered, params, domains):
    prompts, images = rendered[name]
    detector = make_detector(params.detector, domains[name])
    found = [detector.detect(g.image) for g in images]
    s = score_scenes([g.truth for g in images], found).summary()
    assert s["truth_isolated"] > 3 * SCENES
    assert s["recall_isolated"] >= 0.9, s
    assert s["category_accuracy_isolated"] >= 0.9, s
    assert s["precision"] >= 0.9, s
    assert s["recall"] >= 0.6, s  # overlapping objects merge; the target is on the others
    ws = domains[name].ws
    for objs in found:
        for o in objs:
            assert o.category in domains[name].categories
            assert 0.0 < o.confidence <= 1.0
            assert abs(o.x) <= ws.width / 2 and abs(o.y) <= ws.height / 2
            # An upright box is the box of pixels in the image; a turned one is fitted to them, and
            # at the table's edge its corners (not pixels) may overhang it: 7 cm at most measured
            # (a laptop at 45 degrees merged with what lies beside it).
            upright = abs(math.remainder(o.yaw, math.pi / 2)) < 1e-9
            assert ws.contains(o, tol=0.01 if upright else 0.1), o


def test_blank_table_has_no_objects(params, dinner):
    rng = np.random.default_rng(0)
    wood = np.clip(np.array([150, 100, 62]) * (1 + 0.05 * rng.standard_normal((240, 1, 1))), 0, 255)
    image = Image.fromarray(np.broadcast_to(wood, (240, 360, 3)).astype(np.uint8))
    assert make_detector(params.detector, dinner).detect(image) == []


def test_truncated_png_is_a_named_error(tmp_path):
    path = tmp_path / "bad.png"
    buf = tmp_path / "good.png"
    Image.new("RGB", (50, 40), (10, 20, 30)).save(buf)
    path.write_bytes(buf.read_bytes()[:60])
    with pytest.raises(DetectorError, match="bad.png"):
        load_image(path)


def test_unknown_backend_is_named(dinner):
    with pytest.raises(DetectorError, match=r"^params.yaml detector._target_: lvdiffusor.detect.nope.Nope: .*nope"):
        make_detector({"_target_": "lvdiffusor.detect.nope.Nope", "name": "nope"}, dinner)
    with pytest.raises(DetectorError, match=r"^params.yaml detector._target_: missing"):
        make_detector({"name": "pixels"}, dinner)


def test_stage_writes_outputs_and_skips_a_truncated_png(root, tmp_path, rendered, domains):
    from lvdiffusor.data import LAYOUT_SCHEMA, PROMPTS_SCHEMA, read_table, scenes_to_frame, write_table
    from lvdiffusor.scene import Scene

    name = "dinner_vanilla"
    prompts, images = rendered[name]
    prompts, images = prompts.head(6), images[:6]
    data = tmp_path / "data" / name
    (data / "images").mkdir(parents=True)
    write_table(prompts, data / "prompts.parquet", PROMPTS_SCHEMA)
    truth = [Scene(sid, g.truth) for sid, g in zip(prompts["scene_id"], images)]
    write_table(scenes_to_frame(truth, name, dict(zip(prompts["scene_id"], prompts["split"]))), data / "vlm_truth.parquet",
                LAYOUT_SCHEMA)
    for sid, g in zip(prompts["scene_id"], images):
        g.image.save(data / "images" / f"{sid}.png")
    bad = data / "images" / f"{prompts['scene_id'].iloc[0]}.png"
    bad.write_bytes(bad.read_bytes()[:200])
    empty = data / "images" / f"{prompts['scene_id'].iloc[1]}.png"
    Image.new("RGB", images[1].image.size, (150, 100, 62)).save(empty)  # a bare table
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    env = {**os.environ, "LVD_ROOT": str(tmp_path), "LVD_TRACKING": "0"}
    res = subprocess.run(
        [sys.executable, str(root / "stages" / "detect.py"), "--domain", name, "--params", str(root / "params.yaml")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert bad.name in res.stderr and f"no objects detected in {empty.name}" in res.stderr
    assert res.stdout.strip().startswith(f"detect {name}: 5 images (1 unreadable, 1 with no detections)")
    metrics = json.loads((tmp_path / "reports" / "domains" / name / "detect.json").read_text())
    assert metrics["images"] == 5 and metrics["unreadable_images"] == 1
    assert metrics["scenes_without_detections"] == 1
    assert metrics["recall_isolated"] >= 0.6  # the bare table's truth counts as missed
    per = metrics["per_category"]
    assert sum(c["drawn"] for c in per.values()) == metrics["truth"]
    assert sum(c["correct"] for c in per.values()) == metrics["correct"]
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pq.read_schema(data / "detections.parquet")
    assert schema.names == list(LAYOUT_SCHEMA) + ["confidence", "prompt", "seed", "image_path", "vlm", "detector"]
    assert schema.field("confidence").type == pa.float32() and schema.field("seed").type == pa.int64()
    table = read_table(data / "detections.parquet", LAYOUT_SCHEMA)
    assert set(table["scene_id"]) == set(prompts["scene_id"].iloc[2:])
    assert set(table["detector"]) == {"pixels"} and set(table["vlm"]) == {"procedural"}
    assert table["image_path"].iloc[0].startswith(f"data/{name}/images/")
    overlay = Image.open(tmp_path / "reports" / "domains" / name / "detections_overlay.png")
    assert overlay.width > 360 and overlay.height > 240


@pytest.fixture(scope="module")
def upright_prototypes(params, domains):
    """Prototypes fitted on upright photos, as `vlm.orientations: false` asks (README): the packaged
    ones are fitted on photos drawn at their yaws. 120 scenes per scenario, of the fit's own seed."""
    from omegaconf import OmegaConf

    from lvdiffusor.jobs.fit_prototypes import fit_scenario

    upright = OmegaConf.merge(params, {"vlm": {"orientations": False}})
    out = {"scenarios": {}, "edge_px": {}}
    for name in ("dinner_vanilla", "office_vanilla"):
        table, edge, _, _ = fit_scenario(upright, domains[name], 120)
        out["scenarios"][domains[name].scenario] = table
        out["edge_px"][domains[name].scenario] = edge
    return out


def test_upright_tables_read_upright(rendered_upright, upright_prototypes, params, domains):
    """On the VLM's upright tables (every yaw 0), the readings along a blob's smallest box and a
    quarter turn away seldom turn what is upright: at most 5% of the box-like objects found carry
    a yaw, and none more than 5 degrees from upright (a quarter turn of a box-like object is its
    width and height swapped, not a yaw a quarter turn off: both read back as the same box).
    With prototypes fitted on upright photos, as that mode asks."""
    import math

    for name, (_, images) in rendered_upright.items():
        domain = domains[name]
        detector = PixelDetector(params.detector, domain, prototypes=upright_prototypes)
        yaws = [o.yaw for g in images for o in detector.detect(g.image) if domain.symmetry(o.category) == "pi"]
        turned = [y for y in yaws if y != 0.0]
        assert len(yaws) > 2 * SCENES and len(turned) <= 0.05 * len(yaws), (name, len(turned), len(yaws))
        off = [abs((y + math.pi / 4) % (math.pi / 2) - math.pi / 4) for y in turned]
        assert all(d <= math.radians(5.0) for d in off), (name, max(off))


def _turned_tables(domain, count: int, seed: int, quarters: bool = False):
    """Returns `count` tables of four objects of the domain, each at a random yaw (a random quarter
    turn with `quarters`), 3 cm apart."""
    import math

    from lvdiffusor.functional import has_collision
    from lvdiffusor.scene import Scene, SceneObject

    rng = np.random.default_rng(seed)
    tables = []
    for _ in range(count):
        objs = []
        while len(objs) < 4:
            c = str(rng.choice(domain.categories))
            spec = domain.vocabulary[c]
            hx, hy = domain.ws.width / 2 - 0.15, domain.ws.height / 2 - 0.15
            o = SceneObject(c, rng.uniform(*spec.width), rng.uniform(*spec.height), rng.uniform(-hx, hx),
                            rng.uniform(-hy, hy),
                            yaw=int(rng.integers(4)) * math.pi / 2 if quarters else rng.uniform(-math.pi, math.pi))
            apart = [SceneObject(q.category, q.width + 0.03, q.height + 0.03, q.x, q.y, yaw=q.yaw) for q in objs + [o]]
            if not has_collision(Scene("t", apart), domain) and domain.ws.contains(o):
                objs.append(o)
        tables.append(objs)
    return tables


@pytest.mark.parametrize("name,categories", [
    ("dinner_vanilla", ("knife", "fork", "spoon", "napkin", "cup")),
    ("office_vanilla", ("keyboard", "book", "notebook", "phone", "laptop", "monitor", "mug", "mouse")),
])
def test_turned_objects_are_found_with_their_yaw(name, categories, params, domains):
    """Objects drawn at random yaws (the renderer's turned drawing) are found at their pose with
    their yaw: per category, most of them, a median yaw error (modulo the symmetry) under 3
    degrees. Pens are not read well yet (README, orientation)."""
    from lvdiffusor.detect.metrics import yaw_errors
    from lvdiffusor.scene import PixelFrame
    from lvdiffusor.vlm.draw import render

    domain = domains[name]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 360)
    rng = np.random.default_rng(11)
    tables = _turned_tables(domain, 40, 5)
    found = [detector.detect(render(objs, frame, domain.scenario, rng)) for objs in tables]
    errors = yaw_errors(tables, found, {c: domain.symmetry(c) for c in domain.categories}, iou_threshold=0.3)
    for c in categories:
        drawn = sum(o.category == c for objs in tables for o in objs)
        assert len(errors.get(c, [])) >= 0.6 * drawn, (c, len(errors.get(c, [])), drawn)
        assert np.median(errors[c]) < 3.0, (c, np.median(errors[c]))
        if domain.symmetry(c) == "none":  # the handle's direction: read from all its pixels, not its tip
            assert np.median(errors[c]) < 1.5 and np.percentile(errors[c], 90) < 5.0, (c, sorted(errors[c]))


@pytest.mark.parametrize("name,category", [("dinner_vanilla", "cup"), ("office_vanilla", "mug")])
def test_a_handle_at_a_quarter_turn_reads_at_that_quarter(name, category, params, domains):
    """A cup or mug drawn with its handle square to the image (every upright photo, and a quarter
    turn of it) is read with that yaw, not a few degrees off it (the handle's tip pixel, which the
    heading followed before, gave a median error over 5 degrees on upright photos)."""
    from lvdiffusor.detect.metrics import yaw_errors
    from lvdiffusor.scene import PixelFrame
    from lvdiffusor.vlm.draw import render

    domain = domains[name]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 360)
    rng = np.random.default_rng(12)
    tables = _turned_tables(domain, 40, 6, quarters=True)
    found = [detector.detect(render(objs, frame, domain.scenario, rng)) for objs in tables]
    errors = yaw_errors(tables, found, {c: domain.symmetry(c) for c in domain.categories}, iou_threshold=0.3)[category]
    assert len(errors) >= 15, len(errors)
    assert np.mean(np.asarray(errors) < 0.5) >= 0.9, sorted(errors)


def test_a_lone_turned_box_is_not_cut_by_colour(params, domains, monkeypatch):
    """A keyboard or a book lying askew fills its upright box as none does, so it looked like a
    merge of two objects and was cut by colour (and the cut judged and refused) on every photo: a
    blob that fills its smallest box is judged read turned back, where it is what it is. Its
    colours are its own pixels' either way, so what lies on it is still cut off by colour."""
    from lvdiffusor.detect import pixels
    from lvdiffusor.scene import PixelFrame, SceneObject
    from lvdiffusor.vlm.draw import render

    domain = domains["office_vanilla"]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 560)
    cuts = []
    split = pixels.PixelDetector._colour_split
    monkeypatch.setattr(pixels.PixelDetector, "_colour_split", lambda self, *a, **k: cuts.append(1) or split(self, *a, **k))
    for category, yaw in (("keyboard", 0.35), ("book", -0.6), ("notebook", 1.1)):
        spec = domain.vocabulary[category]
        obj = SceneObject(category, float(np.mean(spec.width)), float(np.mean(spec.height)), 0.0, 0.0, yaw=yaw)
        found = detector.detect(render([obj], frame, domain.scenario, np.random.default_rng(3)))
        assert [o.category for o in found] == [category], (category, found)
    assert not cuts, f"{len(cuts)} colour cuts of lone objects"


def test_a_fork_lying_across_the_image_is_one_fork(params, domains):
    """A fork drawn a quarter turn from upright (the dessert fork above the plate, a sloppy
    table's) is drawn as its head beside its handle, a few pixels apart. The two lie in a row, and
    their union fits a fork only read a quarter turn away: judged as it lay, it fitted nothing, the
    two were never joined, and no fork was found in any such photo."""
    from lvdiffusor.scene import PixelFrame, SceneObject
    from lvdiffusor.vlm.draw import render

    domain = domains["dinner_vanilla"]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 360)
    spec = domain.vocabulary["fork"]
    found = []
    for k in range(8):
        rng = np.random.default_rng(100 + k)
        fork = SceneObject("fork", float(rng.uniform(*spec.width)), float(rng.uniform(*spec.height)),
                           float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1)),
                           yaw=math.pi / 2 + math.radians(float(rng.uniform(-1.0, 1.0))))
        found.append([o.category for o in detector.detect(render([fork], frame, domain.scenario, rng))])
    assert sum(cats == ["fork"] for cats in found) >= 7, found


def test_a_cup_on_its_saucer_is_a_cup_and_a_saucer(params, domains):
    """A cup standing on its saucer is one blob, cut by colour into the saucer's ring and the cup.
    The cut pieces have no blur halo where they meet, yet were measured as if they had (edge_px
    off every side), so the cup read a few millimetres too small for a cup and the cut was
    refused; and where the cup's dark drink fell in a colour of its own, the drink was a third
    piece that fitted nothing. Both together read the pair as one bowl in 9 of 10 upright
    photos: the pipeline's cup recall was 0.42."""
    from lvdiffusor.scene import PixelFrame, SceneObject
    from lvdiffusor.vlm.draw import render

    domain = domains["dinner_vanilla"]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 360)
    cup, saucer = domain.vocabulary["cup"], domain.vocabulary["saucer"]
    found = []
    for k in range(20):
        rng = np.random.default_rng(200 + k)
        x, y = float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1))
        objs = [SceneObject("saucer", float(rng.uniform(*saucer.width)), float(rng.uniform(*saucer.height)), x, y),
                SceneObject("cup", float(rng.uniform(*cup.width)), float(rng.uniform(*cup.height)), x, y)]
        found.append(sorted(o.category for o in detector.detect(render(objs, frame, domain.scenario, rng))))
    assert sum(cats == ["cup", "saucer"] for cats in found) >= 12, found


def test_a_piece_inside_another_joins_it_unless_the_two_stack(params, domains):
    """_absorb_enclosed: a cup's drink inside its rim joins the rim; a cup inside its saucer's ring
    stays a cup of its own (the domain stacks cups on saucers); a piece beside another is left."""
    from lvdiffusor.detect.blobs import Piece
    from lvdiffusor.scene import PixelFrame

    domain = domains["dinner_vanilla"]
    detector = make_detector(params.detector, domain)
    ppm = PixelFrame.for_image(domain.ws, 360).pixels_per_metre

    def frame_of(h: int, w: int, hole: int) -> np.ndarray:
        m = np.ones((h, w), dtype=bool)
        m[hole:-hole, hole:-hole] = False
        return m

    e = 2 * round(detector.edge_px)  # pieces are measured less the blur edge, as blobs are
    saucer = Piece(0, 0, frame_of(58 + e, 58 + e, 10))  # 0.145 m square: a saucer, the cup in its hole
    rim = Piece(12, 7, frame_of(34 + e, 44 + e, 6))  # 0.11 x 0.085 m: a cup, its drink cut out
    drink = Piece(20, 15, np.ones((20, 30), dtype=bool))
    beside = Piece(0, 70, np.ones((20, 20), dtype=bool))
    out = detector._absorb_enclosed([saucer, rim, drink, beside], ppm)
    assert len(out) == 3, [p.box for p in out]
    assert saucer in out and beside in out
    (cup,) = [p for p in out if p is not saucer and p is not beside]
    assert cup.box == rim.box
    assert cup.mask.sum() == rim.mask.sum() + drink.mask.sum()


def test_a_turned_object_is_measured_less_its_wider_blur_edge(params, domains):
    """An object drawn turned is resampled, so its silhouette is wider than an upright one's: the
    prototypes' fit measures that widening along the drawn yaw (fit_prototypes._turned_edge), and
    the detector takes it off the sizes it reads along a turned box (edge_turned_px), where it
    took edge_px off before (a fork 4 degrees off read 5 mm wide, a spoon's width); where the fit
    measured a category's own widening along its width and length (a thin knife's width widens
    more), that one."""
    import copy

    from lvdiffusor.jobs.fit_prototypes import _turned_edge
    from lvdiffusor.scene import PixelFrame, SceneObject
    from lvdiffusor.vlm.draw import render

    domain = domains["dinner_vanilla"]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 360)
    ppm = frame.pixels_per_metre
    edges, knives = [], []
    for k in range(12):
        rng = np.random.default_rng(300 + k)
        spec = domain.vocabulary["knife"]
        knife = SceneObject("knife", float(np.mean(spec.width)), float(np.mean(spec.height)), 0.0, 0.0,
                            yaw=float(rng.uniform(0.2, 1.2)))
        image = render([knife], frame, domain.scenario, rng)
        seg = detector.segment(image)
        (comp,) = detector.components(seg)
        edges += _turned_edge(detector, comp, knife, ppm)
        knives.append(image)
    assert len(edges) >= 16
    assert np.median(edges) > detector.edge_px + 0.2, (np.median(edges), detector.edge_px)
    # The detector reads a turned knife's width less twice the knife's own widening along its width
    # (edge_turned in its table): a wider edge there, a narrower knife, as long.
    own = detector.edge_turned_own[domain.categories.index("knife")]
    assert own[0] > detector.edge_turned_px, "a thin knife's width widens more than a turned object's on average"
    wider = copy.deepcopy(load_prototypes())
    wider["scenarios"][domain.scenario]["knife"]["edge_turned"] = [own[0] + 0.25, own[1]]
    narrow = PixelDetector(params.detector, domain, prototypes=wider)
    # Without its own figure a category takes the scenario's (edge_turned_px) on both axes.
    shared = copy.deepcopy(load_prototypes())
    del shared["scenarios"][domain.scenario]["knife"]["edge_turned"]
    plain = PixelDetector(params.detector, domain, prototypes=shared)
    assert plain.edge_turned_own[domain.categories.index("knife")].tolist() == [plain.edge_turned_px] * 2
    for image in knives:
        (a,), (b,) = detector.detect(image), narrow.detect(image)
        assert a.category == b.category == "knife"
        assert b.width == pytest.approx(a.width - 0.5 / ppm, abs=1e-9)
        assert b.height == pytest.approx(a.height, abs=1e-12)


def test_a_turned_object_at_the_tables_edge_is_read_inside_it(params, domains):
    """The photo is the workspace, so an object drawn against the table's edge is in it. A turned
    box fitted to its pixels, widened by the blur, poked out by a pixel or so (a quarter of the
    office photos had one, and the w/o-LLM dataset lost those scenes as outside the workspace): the
    detector moves a turned box that leaves the photo by at most border_px in; a box further out
    keeps its place."""
    from dataclasses import replace

    from lvdiffusor.geometry import footprints
    from lvdiffusor.scene import PixelFrame, SceneObject
    from lvdiffusor.vlm.draw import render

    domain = domains["office_vanilla"]
    detector = make_detector(params.detector, domain)
    loose = make_detector({**to_dict(params.detector), "border_px": 0.0}, domain)
    frame = PixelFrame.for_image(domain.ws, 560)
    ws, spec = domain.ws, domain.vocabulary["book"]
    poked = 0
    for k in range(12):
        rng = np.random.default_rng(500 + k)
        yaw = float(rng.uniform(0.3, 1.2))
        book = SceneObject("book", float(np.mean(spec.width)), float(np.mean(spec.height)), 0.0, 0.0, yaw=yaw)
        # against the right edge of the table: its turned box's corner on the edge
        x, y = ws.clip_centres(np.array([[ws.width, float(rng.uniform(-0.1, 0.1))]]),
                               footprints([[book.width, book.height]], [yaw]))[0]
        image = render([replace(book, x=float(x), y=float(y))], frame, domain.scenario, rng)
        (a,), (b,) = detector.detect(image), loose.detect(image)
        assert a.category == b.category == "book"
        assert ws.contains(a), a
        poked += not ws.contains(b)
        # moved in along x only, and by no more than border_px
        assert a.y == b.y and 0.0 <= b.x - a.x <= detector.border_px / frame.pixels_per_metre + 1e-12
    assert poked >= 3, "without the move, the fitted box pokes out of the table"
    # A box further out than border_px keeps its place.
    far = SceneObject("book", 0.15, 0.22, ws.width / 2, 0.0, yaw=0.5)
    assert detector._inside(far, frame) == far


def test_two_pens_askew_side_by_side_are_two_pens(params, domains):
    """Two pens lying askew a few millimetres apart were joined into one piece: each misfitted a
    pen by its upright box (or by its smallest box less the upright blur edge, where a turned
    pen's blur widens it by twice as much), and together they fitted a phone. A piece is now
    judged by its best reading, along its own box less each category's own widening, so the two
    stay two pens (before this, 4 of these 10 tables read two pens, and most read nothing)."""
    from lvdiffusor.scene import PixelFrame, SceneObject
    from lvdiffusor.vlm.draw import render

    domain = domains["office_vanilla"]
    detector = make_detector(params.detector, domain)
    frame = PixelFrame.for_image(domain.ws, 560)
    spec = domain.vocabulary["pen"]
    width, length = float(np.mean(spec.width)), float(np.mean(spec.height))
    found = []
    for k in range(10):
        rng = np.random.default_rng(700 + k)
        yaw = float(rng.uniform(0.15, 0.4)) * float(rng.choice([-1, 1]))
        a = SceneObject("pen", width, length, 0.2, 0.0, yaw=yaw)
        b = SceneObject("pen", width, length, 0.2 + float(rng.uniform(0.04, 0.06)), float(rng.uniform(-0.02, 0.02)),
                        yaw=yaw + float(rng.uniform(-0.1, 0.1)))
        found.append(sorted(o.category for o in detector.detect(render([a, b], frame, domain.scenario, rng))))
    assert sum(cats == ["pen", "pen"] for cats in found) >= 9, found
