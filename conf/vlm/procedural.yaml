# The embedded text-to-image stand-in: parses the prompt, draws a top-down photo-like PNG.
# Its error rates imitate what the paper observes of real VLMs.
_target_: lvdiffusor.vlm.procedural.ProceduralVlm   # the class this block builds (Hydra instantiate)
name: procedural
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
  sloppy_scatter: 0.08      # std of the extra scatter of a sloppy scene (m)
