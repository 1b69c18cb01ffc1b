# The procedural VLM's world, one block per scenario (conf/vlm/procedural.yaml `conventions` names
# this file): where photos of tidy tables and desks put each object (vlm.config.PhotoMode explains
# the fields). Written from the sources listed, never from conf/scenario's `rules:`; where
# they disagree the photos win (the glass straight above the plate, the napkin under the fork, the
# bowl on the plate, the phone by the mouse, the pen on the notebook). Canonical right-handed frame
# (+x the user's right, +y away from the user, metres); a left-handed photo is the mirror. The
# modes' p are judgement from the sources' descriptions and the photos browsed, not counts. `yaw`
# (degrees: mean, std) is how each mode's object lies in the photo; its spread is judgement too.
dinner:
  sources:
    - "Emily Post Institute, Table Setting Guides (basic, informal, formal): forks left of the plate, knife blade-in then spoons right, water glass above the knife, napkin left of the forks or under them, cup and saucer above and right of the spoons"
    - "Debrett's, table setting (British): dessert spoon laid above the plate"
    - "Martha Stewart Living, How to Set a Table (casual): soup bowl set on the dinner plate, napkin under the fork"
    - "Photo collections browsed, not counted: Unsplash and Pexels searches 'place setting top view', 'table setting flat lay' (cutlery along the diner's line of sight; a cup's handle turned to the right, towards 4 o'clock; the dessert spoon above the plate lies across it)"
  root: {category: plate, x: [0.0, 0.03], front_gap: [0.11, 0.025], size: [0.26, 0.26], yaw: [0, 0]}
  repeat_gap: [0.02, 0.008]
  objects:
    fork:
      - {p: 1.0, at: beside, anchor: [plate], side: left, gap: [0.018, 0.007], dx: [0.0, 0.0], dy: [0.0, 0.012], yaw: [0, 2.5]}
    knife:
      - {p: 1.0, at: beside, anchor: [plate], side: right, gap: [0.018, 0.007], dx: [0.0, 0.0], dy: [0.0, 0.012], yaw: [0, 2.5]}
    spoon:
      - {p: 0.85, at: beside, anchor: [knife, plate], side: right, gap: [0.015, 0.006], dx: [0.0, 0.0], dy: [0.0, 0.012], yaw: [0, 2.5]}
      - {p: 0.15, at: above, anchor: [plate], side: null, gap: [0.02, 0.008], dx: [0.0, 0.03], dy: [0.0, 0.0], yaw: [90, 4]}       # dessert spoon above the plate
    napkin:
      - {p: 0.65, at: beside, anchor: [fork, plate], side: left, gap: [0.02, 0.008], dx: [0.0, 0.0], dy: [0.0, 0.015], yaw: [0, 3]}
      - {p: 0.35, at: resting, anchor: [fork], side: null, gap: [0.0, 0.0], dx: [-0.03, 0.01], dy: [0.0, 0.015], yaw: [0, 5]}        # the fork lies on it
    glass:
      - {p: 0.7, at: above, anchor: [knife, plate], side: null, gap: [0.02, 0.008], dx: [0.01, 0.012], dy: [0.0, 0.0], yaw: [0, 0]}
      - {p: 0.3, at: above, anchor: [plate], side: null, gap: [0.02, 0.01], dx: [0.0, 0.04], dy: [0.0, 0.0], yaw: [0, 0]}        # straight above the plate
    bowl:
      - {p: 0.45, at: resting, anchor: [plate], side: null, gap: [0.0, 0.0], dx: [0.0, 0.01], dy: [0.0, 0.01], yaw: [0, 0]}           # soup bowl on the plate
      - {p: 0.55, at: above, anchor: [plate], side: null, gap: [0.02, 0.008], dx: [0.0, 0.015], dy: [0.0, 0.0], yaw: [0, 0]}
    saucer:
      - {p: 1.0, at: beside, anchor: [knife, plate], side: right, gap: [0.03, 0.01], dx: [0.0, 0.0], dy: [0.09, 0.03], yaw: [0, 0]}
    cup:
      - {p: 1.0, at: resting, anchor: [saucer], side: null, gap: [0.0, 0.0], dx: [0.0, 0.004], dy: [0.0, 0.004], yaw: [-30, 12]}
      - {p: 0.0, at: beside, anchor: [knife, plate], side: right, gap: [0.03, 0.01], dx: [0.0, 0.0], dy: [0.09, 0.03], yaw: [-30, 12]}
office:
  sources:
    - "OSHA, Computer Workstations eTool: monitor directly in front of the user behind the keyboard, mouse beside the keyboard at its level, the telephone on the non-dominant side for one who writes while calling"
    - "Cornell University Ergonomics Web, computer workstation guidelines: keyboard and mouse at the front edge, monitor at arm's length straight ahead"
    - "Mayo Clinic, Office ergonomics: your how-to guide: the phone, stapler and other things used often within easy reach"
    - "Photo collections browsed, not counted: Unsplash and Pexels searches 'desk setup top view', 'workspace flat lay' (the phone by the mouse, a pen on the notebook, the mug behind the mouse, the lamp in a back corner; keyboard and screens square to the user, a phone, a book or a pen often at an angle, the mug's handle to the mousing hand)"
    - "Handwriting guides (the Zaner-Bloser method among them): a right-handed writer slants the paper, its top turned to the left"
  root: {category: keyboard, x: [0.0, 0.04], front_gap: [0.12, 0.025], size: [0.42, 0.14], yaw: [0, 1.5]}
  repeat_gap: [0.03, 0.01]
  objects:
    monitor:
      - {p: 1.0, at: above, anchor: [keyboard], side: null, gap: [0.085, 0.02], dx: [0.0, 0.02], dy: [0.0, 0.0], yaw: [0, 1.5]}
    mouse:
      - {p: 1.0, at: beside, anchor: [keyboard], side: right, gap: [0.055, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.015], yaw: [4, 5]}
    notebook:
      - {p: 0.6, at: beside, anchor: [keyboard], side: left, gap: [0.05, 0.02], dx: [0.0, 0.0], dy: [0.02, 0.03], yaw: [0, 6]}
      - {p: 0.4, at: beside, anchor: [mouse, keyboard], side: right, gap: [0.05, 0.02], dx: [0.0, 0.0], dy: [0.03, 0.03], yaw: [15, 10]}  # at the writing hand
    pen:
      - {p: 0.55, at: resting, anchor: [notebook], side: null, gap: [0.0, 0.0], dx: [0.05, 0.02], dy: [0.0, 0.02], yaw: [0, 10]}
      - {p: 0.45, at: beside, anchor: [mouse, keyboard], side: right, gap: [0.04, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.02], yaw: [0, 8]}
    phone:
      - {p: 0.5, at: beside, anchor: [mouse, keyboard], side: right, gap: [0.04, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.02], yaw: [0, 12]}  # by the mouse
      - {p: 0.5, at: beside, anchor: [keyboard], side: left, gap: [0.05, 0.02], dx: [0.0, 0.0], dy: [0.0, 0.02], yaw: [0, 12]}
    mug:
      - {p: 0.7, at: above, anchor: [mouse, keyboard], side: null, gap: [0.05, 0.02], dx: [0.04, 0.03], dy: [0.0, 0.0], yaw: [-20, 20]}  # behind the mouse
      - {p: 0.3, at: beside, anchor: [keyboard], side: left, gap: [0.06, 0.02], dx: [0.0, 0.0], dy: [0.05, 0.04], yaw: [-20, 20]}
    laptop:
      - {p: 0.7, at: beside, anchor: [monitor], side: left, gap: [0.05, 0.02], dx: [0.0, 0.0], dy: [-0.01, 0.02], yaw: [0, 3]}
      - {p: 0.3, at: beside, anchor: [monitor], side: right, gap: [0.05, 0.02], dx: [0.0, 0.0], dy: [-0.01, 0.02], yaw: [0, 3]}
    lamp:
      - {p: 0.65, at: corner, anchor: [], side: left, gap: [0.03, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.0], yaw: [0, 0]}
      - {p: 0.35, at: corner, anchor: [], side: right, gap: [0.03, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.0], yaw: [0, 0]}
    book:
      - {p: 0.6, at: corner, anchor: [], side: left, gap: [0.03, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.0], yaw: [0, 10]}
      - {p: 0.4, at: corner, anchor: [], side: right, gap: [0.03, 0.015], dx: [0.0, 0.0], dy: [0.0, 0.0], yaw: [0, 10]}
