num_samples: 10          # K goals per test configuration
kl:
  grid_size: 64          # evaluation grid per axis over the relative-position range
  bandwidth: scott       # scipy gaussian_kde bw_method
  floor: 1.0e-6          # added to both densities before normalising
dallebot:
  max_attempts: 10
gallery_scenes: 4
