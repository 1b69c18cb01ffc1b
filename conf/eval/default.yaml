# Evaluation: the paper's Experiments section, on the pipeline's test split and the hand-made
# benchmark (benchmarks/D.json) of every domain, with every seed of `seeds`.
num_samples: 10          # K goals per test configuration (coverage score is the min over K)
kl:
  # Marginal KL(test || generated) of the relative position of a category pair (paper, App. A).
  # Both densities are scipy gaussian_kde fits evaluated on one grid of relative offsets that
  # spans [-W, W] x [-H, H] for a W x H workspace (every possible offset; the same grid for
  # every method), normalised to probabilities over the grid cells.
  grid_size: 128         # grid points per axis
  bandwidth: scott       # gaussian_kde bw_method: scott, silverman, or a number (the factor)
  min_std: 0.005         # metres added in quadrature to each kernel std: keeps near-constant offsets a proper density
  floor: 1.0e-06         # probability added to every grid cell of both distributions, then renormalised
  # The relative yaw of each pair (issue 31): wrapped-normal densities on the pair's circle (a half
  # turn when either is half-turn symmetric; no term when either is round), the same floor.
  yaw_bins: 90           # cells on the circle (2 degrees each on a half turn)
  yaw_std_deg: 5.0       # the kernel's std: a relative yaw a rule holds constant still has a proper density (as min_std)
dallebot:
  max_attempts: 10       # images per goal before the attempt counts as failed (then a Rand-No-Coll goal is scored)
workers: 0               # processes (0: one per core, or up to twice that where the test sets' sizes would leave a core idle at the end; lvdiffusor.workers.balanced_workers): baselines and evaluate run one (seed, test set) each (baselines, with a single task, DALL-E-Bot-style's images and detections); compare one test set each; the same files with any number
rand_no_coll:
  max_tries: 200         # draws per object before the layout restarts
  max_restarts: 100      # layouts restarted before the scene is reported as unplaceable
gallery_scenes: 4        # test scenes drawn per method in reports/domains/D/figures/<test set>_gallery.png, and in <test set>_behind_dallebot.png (0: neither)
benchmark_scenes: null   # the first this many hand-made benchmark layouts are scored (null: all)
