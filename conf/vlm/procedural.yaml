# The embedded text-to-image stand-in: parses the prompt, draws a top-down photo-like PNG.
# Its error rates imitate what the paper observes of real VLMs.
_target_: lvdiffusor.vlm.procedural.ProceduralVlm   # the class this block builds (Hydra instantiate)
name: procedural
# Draw each object at its photo `yaw` (below) with the turning mistakes, or every object upright.
# On since issue 30's detector work: on 120 photos per domain of prompts seed 777001 (`lvd bench
# images --count 120 --repeats 1 --prompts-seed 777001 --orientations off|on`, prototypes fitted on
# photos drawn at their yaws), recall / category accuracy off -> on: 0.824/0.983 -> 0.788/0.969
# (dinner_vanilla), 0.845/0.975 -> 0.836/0.961 (dinner_lefthanded), 0.868/0.986 -> 0.883/0.992
# (office_vanilla), 0.873/0.983 -> 0.850/0.984 (office_lefthanded). On objects that overlap no
# other, recall is as high turned and accuracy at most 1.1 points lower; the loss overall is in
# sloppy scenes, whose objects lie at any yaw and, turned, overlap more often.
# `false` draws exactly what the VLM drew before yaws existed; refit the detector's prototypes
# (`python -m lvdiffusor.jobs.fit_prototypes`) after switching, as they are fitted on these photos.
orientations: true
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
