# GroundingDINO through transformers, offline from the local hub cache.
name: grounding_dino
model: IDEA-Research/grounding-dino-tiny
local_path: null
threshold: 0.35
text_threshold: 0.25
nms_iou: 0.5
batch_size: 4
