"""The GroundingDINO backend with a stand-in model and processor (no transformers needed),
and with the real grounding-dino-tiny where transformers and its weights are present."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from lvdiffusor.detect import DetectorError, make_detector
from lvdiffusor.detect.grounding_dino import GroundingDinoDetector

CFG = {
    "_target_": "lvdiffusor.detect.grounding_dino.GroundingDinoDetector",
    "name": "grounding_dino",
    "model": "IDEA-Research/grounding-dino-tiny",
    "local_path": None,
    "threshold": 0.35,
    "text_threshold": 0.25,
    "nms_iou": 0.5,
    "cross_class_iou": 0.7,
    "batch_size": 2,
}


class StandInInputs(dict):
    def to(self, device):
        self["moved_to"] = device
        return self


class StandInModel:
    def to(self, device):
        return self

    def __call__(self, **inputs):
        assert inputs["moved_to"] == "cpu"
        return {"pixel_values": inputs["pixel_values"]}


class StandInProcessor:
    """Answers like GroundingDinoProcessor: phrases merged, sub-words, duplicates."""

    def __init__(self, results):
        self.results = results
        self.calls = []

    def __call__(self, images, text, return_tensors):
        self.calls.append(("call", len(images), text))
        return StandInInputs(
            input_ids=torch.ones((len(images), 5), dtype=torch.long),
            pixel_values=torch.zeros((len(images), 3, 8, 8)),
        )

    def post_process_grounded_object_detection(self, outputs, input_ids, *, threshold, text_threshold, target_sizes):
        self.calls.append(("post", threshold, text_threshold, list(target_sizes)))
        return [self.results[i] for i in range(len(target_sizes))]


def dinner_result():
    # Pixel boxes on a 360 x 240 image of the 0.9 x 0.6 m dinner table (400 px per metre).
    return {
        "boxes": torch.tensor(
            [
                [100.0, 50.0, 204.0, 154.0],  # plate
                [101.0, 51.0, 204.0, 154.0],  # the plate again, worse score
                [250.0, 80.0, 262.0, 156.0],  # 0.03 x 0.19 m: a fork's size
                [250.0, 80.0, 261.0, 156.0],  # the same box under another name
                [300.0, 70.0, 308.0, 156.0],  # 0.02 x 0.215 m: a knife
                [0.0, 0.0, 360.0, 240.0],  # the table itself
            ]
        ),
        "scores": torch.tensor([0.9, 0.6, 0.8, 0.5, 0.7, 0.95]),
        "text_labels": ["plate", "a plate", "fork knife", "spoon", "kn", "table"],
    }


def test_stand_in_maps_labels_runs_nms_and_converts_to_metres(dinner):
    processor = StandInProcessor([dinner_result(), {"boxes": torch.zeros((0, 4)), "scores": torch.zeros(0), "text_labels": []}])
    det = GroundingDinoDetector(CFG, dinner, model=StandInModel(), processor=processor, device="cpu")
    images = [Image.new("RGB", (360, 240)), Image.new("RGB", (360, 240))]
    found = det.detect_batch(images)
    assert found[1] == []
    objs = {o.category: o for o in found[0]}
    assert sorted(objs) == ["fork", "knife", "plate"]
    plate = objs["plate"]
    assert plate.width == pytest.approx(0.26) and plate.height == pytest.approx(0.26)
    assert plate.x == pytest.approx(152 / 400 - 0.45) and plate.y == pytest.approx(0.30 - 102 / 400)
    assert plate.confidence == pytest.approx(0.9)
    assert objs["fork"].confidence == pytest.approx(0.8)
    # The prompt is the vocabulary; the thresholds go by their current names.
    assert processor.calls[0] == ("call", 2, [det.prompt] * 2)
    assert det.prompt.startswith("a plate. a bowl. a fork.")
    assert processor.calls[1] == ("post", 0.35, 0.25, [(240, 360), (240, 360)])


def test_batches_follow_batch_size(dinner):
    processor = StandInProcessor([dinner_result()] * 2)
    det = GroundingDinoDetector(CFG, dinner, model=StandInModel(), processor=processor, device="cpu")
    found = det.detect_batch([Image.new("RGB", (360, 240))] * 3)
    assert len(found) == 3
    assert [c[1] for c in processor.calls if c[0] == "call"] == [2, 1]


def test_legacy_labels_key_is_read(dinner):
    res = dinner_result()
    res["labels"] = res.pop("text_labels")
    det = GroundingDinoDetector(CFG, dinner, model=StandInModel(), processor=StandInProcessor([res]), device="cpu")
    assert len(det.detect(Image.new("RGB", (360, 240)))) == 3


def test_missing_transformers_is_one_clear_error(dinner, monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)  # import now raises ImportError
    with pytest.raises(DetectorError, match="needs transformers"):
        make_detector(CFG, dinner)


def test_missing_local_path_is_named(dinner, tmp_path):
    with pytest.raises(DetectorError, match="not a folder"):
        make_detector({**CFG, "local_path": str(tmp_path / "nope")}, dinner)


@pytest.mark.skipif(importlib.util.find_spec("transformers") is None, reason="transformers is not installed (extra `models`)")
def test_real_grounding_dino_tiny_on_a_rendered_scene(dinner):
    try:
        det = make_detector(CFG, dinner)
    except DetectorError as err:
        pytest.skip(f"grounding-dino-tiny weights are not in the local cache: {err}")
    from lvdiffusor.config import load_params
    from lvdiffusor.vlm import make_vlm

    vlm = make_vlm(load_params().vlm, dinner)
    prompt = ("Realistic photo of a tidy dinner table place setting with one plate, one fork, one knife, "
              "right-handed layout, top-down.")
    image = vlm.generate([prompt], [3])[0].image
    found = det.detect(image)
    assert all(o.category in dinner.categories for o in found)
    assert all(dinner.ws.contains(o, tol=1e-3) for o in found)
    assert np.all([0 <= o.confidence <= 1 for o in found])
