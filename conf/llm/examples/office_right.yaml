# In-context example: an office desk for a right-handed user. The VLM drew the mouse on the
# left (and a second one on the right), the lamp on the dominant side, and a plate that does
# not belong on a desk. The answer keeps one mouse and moves it right of the keyboard, moves the
# lamp to the non-dominant side, and keeps every size.
# Orientation: the keyboard (4 degrees off) and the mouse (18 degrees) are squared up to the user;
# the mug's handle pointed left and is turned right.
scenario: office
handedness: right
items:
  - {category: monitor,  width: 0.55,  height: 0.2,  x: 0.05,  y: 0.25,  confidence: 0.95}
  - {category: keyboard, width: 0.43,  height: 0.14, x: 0.0,   y: -0.12, yaw_deg: 4, confidence: 0.93}
  - {category: mouse,    width: 0.065, height: 0.11, x: -0.3,  y: -0.12, yaw_deg: 18, confidence: 0.85}
  - {category: mouse,    width: 0.065, height: 0.11, x: 0.32,  y: -0.1,  confidence: 0.55}
  - {category: mug,      width: 0.11,  height: 0.09, x: 0.45,  y: 0.1,   yaw_deg: 180, confidence: 0.82}
  - {category: notebook, width: 0.18,  height: 0.25, x: -0.45, y: -0.1,  confidence: 0.80}
  - {category: lamp,     width: 0.17,  height: 0.17, x: 0.55,  y: 0.28,  confidence: 0.70}
  - {category: plate,    width: 0.24,  height: 0.24, x: -0.5,  y: 0.25,  confidence: 0.40}
answer:
  requirements: >-
    The office desk is for a right-handed user. It needs one monitor, one keyboard and one
    mouse; a mug, a notebook, a phone, a lamp, a laptop, up to two pens and up to two books are
    optional. The monitor stands behind the keyboard. The mouse, the mug and the pens lie to the
    right of the keyboard (the dominant hand); the notebook, the phone, the lamp, the books and
    the laptop lie to its left. The keyboard, the monitor, the laptop and the mouse lie square to the user; the mug's handle points to the right. No two objects overlap; every object lies wholly inside the
    1.4 m x 0.8 m desk.
  objects:
    - {id: 0, category: monitor,  width: 0.55,  height: 0.2,  x: 0.05,  y: 0.25, yaw_deg: 0}
    - {id: 1, category: keyboard, width: 0.43,  height: 0.14, x: 0.0,   y: -0.12, yaw_deg: 0}
    - {id: 2, category: mouse,    width: 0.065, height: 0.11, x: 0.3,   y: -0.12, yaw_deg: 0}
    - {id: 4, category: mug,      width: 0.11,  height: 0.09, x: 0.45,  y: 0.1, yaw_deg: 0}
    - {id: 5, category: notebook, width: 0.18,  height: 0.25, x: -0.45, y: -0.1, yaw_deg: 0}
    - {id: 6, category: lamp,     width: 0.17,  height: 0.17, x: -0.5,  y: 0.25, yaw_deg: 0}
  removed:
    - {id: 3, reason: "redundant mouse: one is needed, kept the more confident one"}
    - {id: 7, reason: "a plate is not part of an office desk"}
  rejection: null
