"""GroundingDINO through transformers (optional extra `models`), offline.

The text prompt is the vocabulary ("a plate. a fork. ..."). Boxes come back in pixels with
phrases that may be merged or sub-words; they are mapped onto the vocabulary (ties broken by
how well the box's size fits each category), de-duplicated by per-class then cross-class NMS,
and converted to metres in the table frame.

Its boxes are axis-aligned, so it gives no yaw: every object comes back at yaw 0, and the class
says so (`yaw_known = False`), which stage detect writes to detect.json (`yaw_known`) instead of
yaw errors that would only measure the drawn turns. The way to a yaw, when it is wanted, is a
mask per box (a segmenter such as SAM on each box) and the mask's second moments, as the pixel
detector reads a round-ish blob's axis (detect/pixels.py, `_smallest_box`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from PIL import Image

from lvdiffusor.detect.base import DetectorError
from lvdiffusor.detect.config import GroundingDinoConfig, load_detector_config
from lvdiffusor.detect.labels import label_candidates, text_prompt
from lvdiffusor.detect.nms import class_nms
from lvdiffusor.detect.sizes import size_misfit
from lvdiffusor.domains import Domain
from lvdiffusor.scene import PixelFrame, SceneObject


def load_grounding_dino(cfg: GroundingDinoConfig) -> tuple[Any, Any]:
    """Returns (model, processor) loaded offline from cfg.local_path or the local hub cache."""
    source = cfg.local_path or cfg.model
    if cfg.local_path and not Path(source).is_dir():
        raise DetectorError(f"detector.local_path {source!r} is not a folder")
    try:
        import transformers
    except ImportError:
        raise DetectorError(
            "detector=grounding_dino needs transformers: pip install -e '.[models]'"
        ) from None
    try:
        processor = transformers.AutoProcessor.from_pretrained(source, local_files_only=True)
        model = transformers.AutoModelForZeroShotObjectDetection.from_pretrained(
            source, local_files_only=True
        )
    except (OSError, ValueError) as err:
        raise DetectorError(
            f"GroundingDINO weights {source!r} are not available offline "
            f"(download them once with `hf download {cfg.model}`, or set detector.local_path): "
            f"{str(err).splitlines()[0]}"
        ) from None
    return model.eval(), processor


def pick_device() -> str:
    """Returns the torch device to run on: cuda, then mps, then cpu."""
    import torch

    if torch.cuda.is_available():
        return "cuda"
    if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        return "mps"
    return "cpu"


def _numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    elif isinstance(x, (list, tuple)) and x and hasattr(x[0], "detach"):
        x = [v.detach().cpu().numpy() for v in x]
    return np.asarray(x, dtype=np.float64)


class GroundingDinoDetector:
    """The GroundingDINO backend; `model` and `processor` may be injected (tests, reuse)."""

    name = "grounding_dino"
    yaw_known = False  # axis-aligned boxes: yaw 0 means unknown

    def __init__(
        self,
        cfg: Mapping | GroundingDinoConfig,
        domain: Domain,
        model: Any = None,
        processor: Any = None,
        device: str | None = None,
    ):
        self.cfg = cfg = load_detector_config(cfg)
        self.domain = domain
        self.prompt = text_prompt(domain.categories)
        self.threshold = cfg.threshold
        self.text_threshold = cfg.text_threshold
        self.nms_iou = cfg.nms_iou
        self.cross_class_iou = cfg.cross_class_iou
        self.batch_size = cfg.batch_size
        if model is None or processor is None:
            model, processor = load_grounding_dino(cfg)
        self.device = device or pick_device()
        self.model = model.to(self.device) if hasattr(model, "to") else model
        self.processor = processor

    def detect(self, image: Image.Image) -> list[SceneObject]:
        """Returns the objects found in one image."""
        return self.detect_batch([image])[0]

    def detect_batch(self, images: Sequence[Image.Image]) -> list[list[SceneObject]]:
        """Returns the objects found in each image, running the model batch_size at a time."""
        import torch

        out: list[list[SceneObject]] = []
        for start in range(0, len(images), self.batch_size):
            chunk = [im.convert("RGB") for im in images[start : start + self.batch_size]]
            inputs = self.processor(images=chunk, text=[self.prompt] * len(chunk), return_tensors="pt")
            if hasattr(inputs, "to"):
                inputs = inputs.to(self.device)
            with torch.no_grad():
                outputs = self.model(**inputs)
            results = self.processor.post_process_grounded_object_detection(
                outputs,
                inputs["input_ids"],
                threshold=self.threshold,
                text_threshold=self.text_threshold,
                target_sizes=[(im.height, im.width) for im in chunk],
            )
            out.extend(self.to_objects(im, res) for im, res in zip(chunk, results))
        return out

    def to_objects(self, image: Image.Image, result: Mapping) -> list[SceneObject]:
        """Returns the objects of one post-processed result: labels mapped, NMS, metres."""
        # transformers >= 4.51 returns the phrases as `text_labels`; older releases as `labels`.
        phrases = result.get("text_labels", result.get("labels", []))
        boxes = _numpy(result["boxes"]).reshape(-1, 4)
        scores = _numpy(result["scores"]).reshape(-1)
        if len(boxes) == 0:
            return []
        boxes = np.clip(boxes, 0, [image.width, image.height, image.width, image.height])
        frame = PixelFrame.for_image(self.domain.ws, image.width)
        sizes = (boxes[:, 2:] - boxes[:, :2]) / frame.pixels_per_metre
        misfit = size_misfit(sizes, self.domain)
        categories = self.domain.categories
        labels, keep_rows = [], []
        for i, phrase in enumerate(phrases):
            cands = label_candidates(str(phrase), categories)
            if not cands:
                continue  # a phrase outside the vocabulary ("table") is no object of ours
            top = max(s for _, s in cands)
            tied = [c for c, s in cands if s == top]
            labels.append(min(tied, key=lambda c: misfit[i, categories.index(c)]))
            keep_rows.append(i)
        if not keep_rows:
            return []
        rows = np.asarray(keep_rows)
        kept = class_nms(boxes[rows], scores[rows], labels, self.nms_iou, self.cross_class_iou)
        return [
            frame.box_to_object(labels[k], *boxes[rows[k]], confidence=float(scores[rows[k]]))
            for k in kept
        ]
