# GroundingDINO through transformers (extra `models`), offline: from local_path, else the local
# hub cache (local_files_only). The text prompt is the domain vocabulary ("a plate. a fork. ...").
_target_: lvdiffusor.detect.grounding_dino.GroundingDinoDetector   # the class this block builds (Hydra instantiate)
name: grounding_dino
model: IDEA-Research/grounding-dino-tiny
local_path: null
threshold: 0.35          # box score (the old `box_threshold`)
text_threshold: 0.25     # token score for the returned phrase
nms_iou: 0.5             # per-class NMS
cross_class_iou: 0.7     # across classes: one box reported under two names (a cup on its saucer is ~0.45)
batch_size: 4
