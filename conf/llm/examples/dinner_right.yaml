# In-context example: a dinner place setting for a right-handed user. The detections show
# the usual VLM faults: a second fork, an object from outside the setting (a mug), the glass on
# the wrong side and the napkin lying over the fork. The answer keeps what the setting needs,
# moves only what breaks a requirement, and keeps every size.
# Orientation: the knife lay askew (-11 degrees) and is turned parallel to the fork.
scenario: dinner
handedness: right
items:
  - {category: plate,  width: 0.26,  height: 0.26,  x: 0.02,  y: -0.03, confidence: 0.97}
  - {category: fork,   width: 0.028, height: 0.185, x: -0.17, y: -0.04, confidence: 0.91}
  - {category: fork,   width: 0.028, height: 0.185, x: -0.21, y: 0.02,  confidence: 0.62}
  - {category: knife,  width: 0.021, height: 0.215, x: 0.17,  y: -0.05, yaw_deg: -11, confidence: 0.88}
  - {category: spoon,  width: 0.038, height: 0.165, x: 0.205, y: -0.03, confidence: 0.83}
  - {category: glass,  width: 0.078, height: 0.078, x: -0.12, y: 0.2,   confidence: 0.80}
  - {category: napkin, width: 0.14,  height: 0.17,  x: -0.12, y: -0.12, confidence: 0.77}
  - {category: mug,    width: 0.11,  height: 0.09,  x: 0.33,  y: 0.18,  confidence: 0.55}
answer:
  requirements: >-
    The dinner table place setting is for a right-handed user. It needs one plate, one fork and
    one knife; a spoon, a glass, a napkin, a bowl and a cup on its saucer are optional, one each.
    The fork lies to the left of the plate (the non-dominant hand); the knife lies to the right
    of the plate, and the spoon to the right of the knife (the dominant hand). The glass stands
    behind the knife, to the right of the plate. The napkin lies to the left of the plate and of
    the fork. The fork lies square to the user, the knife parallel to the fork and the spoon to the knife; the napkin lies square to the user; the cup's handle points to the right. No two objects overlap; every object lies wholly inside the 0.9 m x 0.6 m table.
  objects:
    - {id: 0, category: plate,  width: 0.26,  height: 0.26,  x: 0.02,  y: -0.03, yaw_deg: 0}
    - {id: 1, category: fork,   width: 0.028, height: 0.185, x: -0.17, y: -0.04, yaw_deg: 0}
    - {id: 3, category: knife,  width: 0.021, height: 0.215, x: 0.17,  y: -0.05, yaw_deg: 0}
    - {id: 4, category: spoon,  width: 0.038, height: 0.165, x: 0.205, y: -0.03, yaw_deg: 0}
    - {id: 5, category: glass,  width: 0.078, height: 0.078, x: 0.19,  y: 0.16, yaw_deg: 0}
    - {id: 6, category: napkin, width: 0.14,  height: 0.17,  x: -0.30, y: -0.04, yaw_deg: 0}
  removed:
    - {id: 2, reason: "redundant fork: one is needed, kept the more confident one"}
    - {id: 7, reason: "a mug is not part of a dinner table place setting"}
  rejection: null
