# In-context example: a dinner place setting for a left-handed user. The VLM ignored the
# handedness (fork left, knife and spoon right, napkin left), drew a second knife and a bowl on
# the plate. The answer mirrors the handed objects across the plate, moves the bowl behind it,
# keeps the cup on its saucer on the dominant (left) side, and keeps every size.
# Orientation: the fork was drawn askew (14 degrees) and is turned square; the cup's handle
# pointed right and is turned to the left hand (yaw_deg 180).
scenario: dinner
handedness: left
items:
  - {category: plate,  width: 0.25, height: 0.25, x: 0.05,  y: -0.05, confidence: 0.96}
  - {category: fork,   width: 0.03, height: 0.18, x: -0.12, y: -0.05, yaw_deg: 14, confidence: 0.90}
  - {category: knife,  width: 0.02, height: 0.21, x: 0.22,  y: -0.04, confidence: 0.87}
  - {category: spoon,  width: 0.04, height: 0.16, x: 0.26,  y: -0.06, confidence: 0.80}
  - {category: bowl,   width: 0.16, height: 0.16, x: 0.06,  y: 0.0,   confidence: 0.70}
  - {category: saucer, width: 0.14, height: 0.14, x: -0.30, y: -0.15, confidence: 0.75}
  - {category: cup,    width: 0.11, height: 0.085, x: -0.28, y: -0.12, yaw_deg: 0, confidence: 0.74}
  - {category: napkin, width: 0.14, height: 0.17, x: -0.35, y: 0.15,  confidence: 0.60}
  - {category: knife,  width: 0.02, height: 0.21, x: 0.30,  y: 0.12,  confidence: 0.50}
answer:
  requirements: >-
    The dinner table place setting is for a left-handed user. It needs one plate, one fork and
    one knife; a spoon, a glass, a napkin, a bowl and a cup on its saucer are optional, one each.
    The fork lies to the right of the plate (the non-dominant hand) and the napkin to the right
    of the fork; the knife lies to the left of the plate, and the spoon to the left of the knife
    (the dominant hand). The bowl stands behind the plate. The saucer lies to the left of the
    plate and the cup stands on it. The fork lies square to the user, the knife parallel to the fork and the spoon to the knife; the napkin lies square to the user; the cup's handle points to the left. No two objects overlap except the cup on its saucer; every
    object lies wholly inside the 0.9 m x 0.6 m table.
  objects:
    - {id: 0, category: plate,  width: 0.25, height: 0.25, x: 0.05,  y: -0.05, yaw_deg: 0}
    - {id: 1, category: fork,   width: 0.03, height: 0.18, x: 0.21,  y: -0.05, yaw_deg: 0}
    - {id: 2, category: knife,  width: 0.02, height: 0.21, x: -0.11, y: -0.04, yaw_deg: 0}
    - {id: 3, category: spoon,  width: 0.04, height: 0.16, x: -0.15, y: -0.05, yaw_deg: 0}
    - {id: 4, category: bowl,   width: 0.16, height: 0.16, x: 0.05,  y: 0.17, yaw_deg: 0}
    - {id: 5, category: saucer, width: 0.14, height: 0.14, x: -0.30, y: -0.15, yaw_deg: 0}
    - {id: 6, category: cup,    width: 0.11, height: 0.085, x: -0.30, y: -0.15, yaw_deg: 180}
    - {id: 7, category: napkin, width: 0.14, height: 0.17, x: 0.33,  y: -0.05, yaw_deg: 0}
  removed:
    - {id: 8, reason: "redundant knife: one is needed, kept the more confident one"}
  rejection: null
