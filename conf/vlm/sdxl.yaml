# SDXL (or SDXL-Turbo) through diffusers, loaded offline from a local folder or the hub cache.
name: sdxl
model: stabilityai/sdxl-turbo
local_path: null
num_inference_steps: 4
guidance_scale: 0.0
batch_size: 4
resolution: 768
pixels_per_metre: null   # derived from resolution and the workspace
