# The embedded text-to-image stand-in: parses the prompt, draws a top-down photo-like PNG.
# Its error rates imitate what the paper observes of real VLMs.
_target_: lvdiffusor.vlm.procedural.ProceduralVlm   # the class this block builds (Hydra instantiate)
name: procedural
# Draw each object at its photo `yaw` (below) with the turning mistakes, or every object upright.
# Off for now (issue 30): the pixel detector does not yet read turned photos within a point of
# upright ones. On 120 photos per domain of prompts seed 777001 (`lvd bench images --count 120
# --repeats 1 --prompts-seed 777001 --orientations off|on`), recall and category accuracy go from
# 0.800/0.958 to 0.759/0.938 (dinner_vanilla), 0.811/0.953 to 0.800/0.932 (dinner_lefthanded),
# 0.863/0.990 to 0.869/0.986 (office_vanilla), 0.877/0.986 to 0.839/0.982 (office_lefthanded):
# most of the loss is in sloppy scenes, whose objects lie at any yaw and touch at any angle.
# `false` draws exactly what the VLM drew before yaws existed.
orientations: false
pixels_per_metre: 400     # dinner 360x240 px, office 560x320 px
noise_sigma: 3.0          # sensor noise, std in 8-bit levels
batch_size: 16            # prompts per generate() call (the imagine stage's batches)
errors:
  missing_object: 0.08      # per scene: one requested object is left out
  duplicate_object: 0.10    # per scene: one requested object is drawn twice
  unexpected_object: 0.15   # per scene: an object from the vocabulary nobody asked for
  ignore_handedness: 0.8    # asked for a left-handed layout, draws a right-handed one
  sloppy: 0.35              # per scene: positions scattered far from the tidy prior
  jitter: 0.02              # std of position noise of every object (m)
  sloppy_scatter: 0.08      # std of the extra scatter of a sloppy scene (m); a sloppy scene's yaws are uniform
  askew: 0.05               # per object (not a round one): turned by a turn no photo gives (a knife askew)
  askew_deg: [12, 40]       # the askew turn's magnitude (degrees, uniform), either way
# The stand-in's world: where photos of tidy tables and desks put each object, and how each lies
# (its `yaw`), per scenario, written from cited sources and never from conf/scenario's `rules:`.
# A file of its own, named here (relative to the project root) and tracked by DVC by its hash:
# edit it, or point this key at a copy beside it in conf/vlm/conventions/.
conventions: conf/vlm/conventions/photos.yaml
