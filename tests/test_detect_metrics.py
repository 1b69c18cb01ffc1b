"""Detection metrics, NMS and label mapping on hand-made cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from lvdiffusor.detect.labels import label_candidates, label_words, text_prompt
from lvdiffusor.detect.metrics import DetectionCounts, isolated, match, score_scene, score_scenes
from lvdiffusor.detect.nms import class_nms, iou_matrix, nms
from lvdiffusor.detect.sizes import size_misfit
from lvdiffusor.scene import SceneObject


def box(cat, x0, y0, x1, y1, conf=1.0):
    return SceneObject(cat, x1 - x0, y1 - y0, (x0 + x1) / 2, (y0 + y1) / 2, conf)


def test_iou_matrix_known_values():
    a = np.array([[0, 0, 2, 2], [0, 0, 1, 1]])
    b = np.array([[1, 0, 3, 2], [5, 5, 6, 6]])
    iou = iou_matrix(a, b)
    assert iou[0, 0] == pytest.approx(2 / 6)
    assert iou[0, 1] == 0.0
    assert iou[1, 0] == 0.0


def test_match_is_one_to_one_and_maximises_iou():
    truth = [box("plate", 0, 0, 1, 1), box("fork", 1.0, 0, 1.2, 1)]
    # d0 overlaps the plate well; d1 overlaps the plate less; d2 is the fork.
    det = [box("plate", 0.05, 0, 1, 1), box("bowl", 0, 0, 0.7, 1), box("knife", 1.0, 0, 1.2, 0.9)]
    pairs = match(truth, det)
    assert [(t, d) for t, d, _ in pairs] == [(0, 0), (1, 2)]
    assert pairs[0][2] == pytest.approx(0.95)
    assert pairs[1][2] == pytest.approx(0.9)


def test_match_needs_iou_threshold():
    truth = [box("plate", 0, 0, 1, 1)]
    det = [box("plate", 0.5, 0, 1.5, 1)]  # IoU 1/3
    assert match(truth, det) == []
    assert len(match(truth, det, iou_threshold=0.3)) == 1


def test_match_prefers_the_assignment_over_greedy():
    # Greedy on d0 would take t0 (IoU 0.8) and leave t1 unmatched; the assignment matches both.
    truth = [box("a", 0, 0, 1, 1), box("b", 0.3, 0, 1.3, 1)]
    det = [box("a", 0.1, 0, 1.1, 1), box("b", -0.1, 0, 0.9, 1)]
    assert len(match(truth, det)) == 2


def test_isolated_marks_overlapping_truth():
    truth = [box("cup", 0, 0, 1, 1), box("saucer", 0.5, 0.5, 1.5, 1.5), box("fork", 3, 3, 4, 4)]
    assert isolated(truth).tolist() == [False, False, True]
    assert isolated([]).tolist() == []


def test_score_scene_exact_counts():
    truth = [
        box("cup", 0, 0, 1, 1),
        box("saucer", 0.5, 0.5, 1.5, 1.5),
        box("fork", 3, 3, 4, 4),
        box("knife", 5, 5, 6, 6),
    ]
    det = [
        box("cup", 0, 0, 1, 1),  # right, not isolated
        box("spoon", 3, 3, 4, 4),  # matched, wrong category, isolated
        box("knife", 5, 5, 6, 6),  # right, isolated
        box("plate", 8, 8, 9, 9),  # false positive
    ]
    c = score_scene(truth, det)
    assert c == DetectionCounts(
        truth=4, detected=4, matched=3, correct=2, truth_isolated=2, matched_isolated=2, correct_isolated=1
    )
    s = c.summary()
    assert s["precision"] == pytest.approx(3 / 4)
    assert s["recall"] == pytest.approx(3 / 4)
    assert s["category_accuracy"] == pytest.approx(2 / 3)
    assert s["recall_isolated"] == pytest.approx(1.0)
    assert s["category_accuracy_isolated"] == pytest.approx(0.5)


def test_per_category_counts_what_each_drawn_category_was_read_as():
    """Stage detect's breakdown: a cup and its saucer read as one bowl lose the cup (unmatched) and
    read the saucer as a bowl; counts follow the totals' matching, summed over scenes."""
    from lvdiffusor.detect.metrics import per_category

    scenes = [
        [box("saucer", 0, 0, 1, 1), box("cup", 0.3, 0.3, 0.7, 0.6), box("fork", 3, 3, 4, 4)],
        [box("saucer", 0, 0, 1, 1), box("cup", 0.3, 0.3, 0.7, 0.6)],
    ]
    found = [
        [box("bowl", 0, 0, 1, 1), box("spoon", 3, 3, 4, 4)],
        [box("saucer", 0, 0, 1, 1), box("cup", 0.3, 0.3, 0.7, 0.6), box("plate", 8, 8, 9, 9)],
    ]
    out = per_category(scenes, found, ["plate", "cup", "saucer", "fork", "bowl"])
    assert list(out) == ["cup", "saucer", "fork"]  # the vocabulary's order, drawn categories only
    assert out["cup"] == {"drawn": 2, "matched": 1, "correct": 1, "recall": 0.5, "category_accuracy": 1.0, "read_as": {}}
    assert out["saucer"] == {"drawn": 2, "matched": 2, "correct": 1, "recall": 1.0, "category_accuracy": 0.5,
                             "read_as": {"bowl": 1}}
    assert out["fork"]["read_as"] == {"spoon": 1} and out["fork"]["category_accuracy"] == 0.0
    total = score_scenes(scenes, found)
    assert sum(c["drawn"] for c in out.values()) == total.truth
    assert sum(c["matched"] for c in out.values()) == total.matched
    assert sum(c["correct"] for c in out.values()) == total.correct


def test_score_scenes_sums_and_handles_empty():
    t = [[box("fork", 0, 0, 1, 1)], []]
    d = [[], [box("fork", 0, 0, 1, 1)]]
    c = score_scenes(t, d)
    assert (c.truth, c.detected, c.matched) == (1, 1, 0)
    assert c.summary()["precision"] == 0.0 and c.summary()["category_accuracy"] == 0.0
    with pytest.raises(ValueError):
        score_scenes(t, d[:1])


def test_nms_keeps_best_of_duplicates():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [20, 20, 30, 30], [0, 0, 10, 9]])
    scores = np.array([0.6, 0.9, 0.5, 0.7])
    assert nms(boxes, scores, 0.5).tolist() == [1, 2]
    assert nms(boxes, scores, 0.95).tolist() == [1, 3, 0, 2]
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).tolist() == []


def test_class_nms_within_then_across_classes():
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10.5], [0, 0, 9.8, 10], [50, 50, 60, 60], [0, 0, 10, 10]])
    scores = np.array([0.9, 0.8, 0.95, 0.4, 0.3])
    labels = ["fork", "fork", "knife", "fork", "spoon"]
    # Per class: fork keeps 0 and 3; knife keeps 2; spoon keeps 4. Across: 2 beats 0 and 4.
    assert class_nms(boxes, scores, labels, 0.5).tolist() == [2, 3]
    # A cross-class threshold above their IoU keeps both names.
    assert sorted(class_nms(boxes, scores, labels, 0.5, cross_class_iou=1.0).tolist()) == [0, 2, 3, 4]


def test_text_prompt_is_the_vocabulary():
    assert text_prompt(["plate", "fork", "apple"]) == "a plate. a fork. an apple."


def test_label_words_joins_word_pieces_and_drops_articles():
    assert label_words("a key ##board") == ["keyboard"]
    assert label_words("The Fork.") == ["fork"]


@pytest.mark.parametrize(
    "label, expected",
    [
        ("fork", ["fork"]),
        ("a plate", ["plate"]),
        ("forks", ["fork"]),
        ("kn", ["knife"]),
        ("fork knife", ["fork", "knife"]),
        ("knife fork", ["knife", "fork"]),
        ("table", []),
        ("board", ["keyboard"]),
        ("book", ["book", "notebook"]),
    ],
)
def test_label_candidates(label, expected):
    vocab = ["plate", "fork", "knife", "keyboard", "notebook", "book"]
    assert [c for c, _ in label_candidates(label, vocab)] == expected


def test_size_misfit_zero_inside_and_log_outside(dinner):
    cats = dinner.categories
    m = size_misfit(np.array([[0.26, 0.26], [0.52, 0.26]]), dinner)
    assert m[0, cats.index("plate")] == 0.0
    assert m[1, cats.index("plate")] == pytest.approx(np.log(0.52 / 0.28))
    assert m[0, cats.index("fork")] > 1.0


def test_runner_batches_skips_unreadable_and_counts_empty(tmp_path):
    from PIL import Image

    from lvdiffusor.jobs.detect import detect_files

    class Batched:
        name = "stand-in"
        batch_size = 2

        def __init__(self):
            self.chunks = []

        def detect(self, image):
            raise AssertionError("the runner must use detect_batch")

        def detect_batch(self, images):
            self.chunks.append(len(images))
            return [[] if im.getpixel((0, 0)) == (0, 0, 0) else [box("plate", 0, 0, 1, 1)] for im in images]

    files = []
    for name, colour in [("a", (9, 9, 9)), ("b", (0, 0, 0)), ("c", (9, 9, 9)), ("d", (9, 9, 9))]:
        Image.new("RGB", (8, 8), colour).save(tmp_path / f"{name}.png")
        files.append(tmp_path / f"{name}.png")
    (tmp_path / "c.png").write_bytes(b"not a png")
    det = Batched()
    run = detect_files(files, det)
    assert det.chunks == [2, 1]
    assert list(run.detections) == ["a", "b", "d"]
    assert run.unreadable == ["c.png"] and run.empty == ["b"]
    assert run.images == 3
