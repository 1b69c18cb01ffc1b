# SDXL (or SDXL-Turbo) through diffusers, loaded offline from a local folder or the hub cache.
# Needs the optional extra (pip install 'lvdiffusor[models]') and, in practice, a GPU.
_target_: lvdiffusor.vlm.sdxl.SdxlVlm   # the class this block builds (Hydra instantiate)
name: sdxl
model: stabilityai/sdxl-turbo   # hub id looked up in the local cache (local_files_only)
local_path: null                # a folder holding the pipeline; wins over `model`
device: auto                    # auto: cuda if available, else cpu with a warning; or cuda / cpu
num_inference_steps: 4          # SDXL-Turbo: 1-4; SDXL base: ~30 with guidance_scale ~7
guidance_scale: 0.0
batch_size: 4
resolution: 768                 # square side the model draws; cropped to the workspace aspect
pixels_per_metre: null          # null: keep `resolution` pixels across the workspace's width
