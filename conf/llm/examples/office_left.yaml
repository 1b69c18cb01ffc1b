# In-context example: an office desk for a left-handed user. The VLM set it up for a
# right-handed one (mouse and pen on the right, phone on the left) and drew a second mug over
# the keyboard. The answer mirrors the handed objects across the keyboard, drops the extra mug,
# and keeps every size.
# Orientation: the keyboard (-13 degrees) is turned square; the phone keeps its 25-degree turn
# (no rule asks otherwise); the mug's handle is turned to the left hand (yaw_deg 180).
scenario: office
handedness: left
items:
  - {category: monitor,  width: 0.58,  height: 0.22,  x: -0.02, y: 0.22,  confidence: 0.94}
  - {category: keyboard, width: 0.42,  height: 0.15,  x: 0.03,  y: -0.15, yaw_deg: -13, confidence: 0.92}
  - {category: mouse,    width: 0.065, height: 0.105, x: 0.33,  y: -0.15, confidence: 0.88}
  - {category: pen,      width: 0.014, height: 0.14,  x: 0.4,   y: -0.1,  confidence: 0.70}
  - {category: phone,    width: 0.075, height: 0.15,  x: -0.45, y: -0.1,  yaw_deg: 25, confidence: 0.80}
  - {category: book,     width: 0.17,  height: 0.24,  x: 0.5,   y: 0.1,   confidence: 0.75}
  - {category: mug,      width: 0.11,  height: 0.09,  x: -0.5,  y: 0.15,  yaw_deg: 0, confidence: 0.81}
  - {category: mug,      width: 0.11,  height: 0.09,  x: -0.05, y: -0.05, confidence: 0.50}
answer:
  requirements: >-
    The office desk is for a left-handed user. It needs one monitor, one keyboard and one
    mouse; a mug, a notebook, a phone, a lamp, a laptop, up to two pens and up to two books are
    optional. The monitor stands behind the keyboard. The mouse, the mug and the pens lie to the
    left of the keyboard (the dominant hand); the notebook, the phone, the lamp, the books and
    the laptop lie to its right. The keyboard, the monitor, the laptop and the mouse lie square to the user; the mug's handle points to the left. No two objects overlap; every object lies wholly inside the
    1.4 m x 0.8 m desk.
  objects:
    - {id: 0, category: monitor,  width: 0.58,  height: 0.22,  x: -0.02, y: 0.22, yaw_deg: 0}
    - {id: 1, category: keyboard, width: 0.42,  height: 0.15,  x: 0.03,  y: -0.15, yaw_deg: 0}
    - {id: 2, category: mouse,    width: 0.065, height: 0.105, x: -0.27, y: -0.15, yaw_deg: 0}
    - {id: 3, category: pen,      width: 0.014, height: 0.14,  x: -0.35, y: -0.12, yaw_deg: 0}
    - {id: 4, category: phone,    width: 0.075, height: 0.15,  x: 0.35,  y: -0.12, yaw_deg: 25}
    - {id: 5, category: book,     width: 0.17,  height: 0.24,  x: 0.5,   y: 0.1, yaw_deg: 0}
    - {id: 6, category: mug,      width: 0.11,  height: 0.09,  x: -0.5,  y: 0.15, yaw_deg: 180}
  removed:
    - {id: 7, reason: "redundant mug: one is needed, kept the more confident one"}
  rejection: null
