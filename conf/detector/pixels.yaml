# The embedded pixel detector (src/lvdiffusor/detect/pixels.py): a background model of the table,
# connected components, and a shape/colour classifier against the vocabulary's size ranges.
# Thresholds are in log colour (0.1 ~ a 10% change); sizes in metres, so any resolution works.
_target_: lvdiffusor.detect.pixels.PixelDetector   # the class this block builds (Hydra instantiate)
name: pixels
chroma_threshold: 0.09   # table chroma is one constant: texture, light and shadows scale all channels
bright_threshold: 0.2    # brighter than the table model by more than its grain explains
dark_threshold: 0.45     # darker than the deepest soft shadow on a plank seam
min_area_m2: 0.0006      # smaller blobs are noise (a pen is ~0.0018 m^2)
column_gap_m: 0.012      # pieces of one object drawn this far apart in a column are merged
split_misfit: 0.12       # a blob misfitting every category by more is cut if its pieces fit better
good_fit: 0.03           # ... and a blob that fits is cut only if every piece fits this well
atypical: 1.0            # colour cuts are tried on blobs whose features are further than this (mean z^2)
max_misfit: 0.45         # a blob that still misfits by more is no object of the vocabulary
size_scale: 0.05         # how strongly the size range outweighs the shape/colour features
min_confidence: 0.3
# Oriented boxes: a blob whose smallest enclosing rectangle is turned by at least turn_min_deg
# from the image axes and smaller than its upright box by at least turn_min_gain (a share of
# its area) is read as a turned object: classified upright (its pixels turned back), its yaw the
# rectangle's angle plus the quarter turn that fits a category best. Any other blob is read as
# before, upright, with the heading test of a cup or mug (handle left or right) on top.
turn_min_deg: 3.0
turn_min_gain: 0.15
border_px: 2.0           # the photo is the workspace: a turned box that leaves it by at most this is moved in
# Fitted per-category feature prototypes; null = the packaged pixel_prototypes.json
# (refit with `python -m lvdiffusor.jobs.fit_prototypes` when the renderer's look changes).
prototypes: null
