# Training the score network (paper, appendix: Adam 2e-4, batch 16). Here a fixed budget of 2,000
# steps at batch 64 with a cosine learning rate from 1.6e-3: on the val splits 2,500 matched the
# paper's settings trained to their plateau at a sixth of the time, and 2,000 matches 2,500 within
# the sampling noise on all four val splits (docs/diffusion.md, "Training budget").
# Training stops on the first of steps / epochs / plateau; nothing depends on the wall clock.
lr: 1.6e-3
batch_size: 64
batching: random      # random batches, or by_size: scenes of one object count per batch (less padding, ~1.5x faster steps)
steps: 2000             # optimizer steps: the budget, the same for every model (training time does not grow with the data)
epochs: 2000
patience_steps: 0       # the plateau: stop when the val loss has not improved for this many steps (0: never)
warmup_steps: 200       # linear learning-rate warm-up
lr_schedule: cosine     # after the warm-up: constant, or cosine (to 0 at `steps`)
grad_clip: 1.0          # max global gradient norm
sigma_sampling: log_uniform  # noise levels of the training steps: log_uniform (t ~ U(eps, 1)) or log_normal (EDM)
log_sigma_mean: -1.2    # log_normal: mean of log sigma (Karras et al. 2022)
log_sigma_std: 1.2      # log_normal: its standard deviation
ema_decay: 0.996        # EMA weights are validated, sampled and saved (a horizon of ~250 steps)
val_every_steps: 250    # one validation and one row of the loss curve per this many steps
val_repeats: 4          # fixed noise draws per validation scene
keep_best: true         # save the EMA weights of the best validation loss (small sets overfit)
checkpoint_every_s: 30  # seconds between atomic checkpoints (resume with `lvd train --resume`)
num_threads: 1          # torch threads for training: on a shared machine a second OpenMP thread waiting for a busy core makes steps 10-100x slower
workers: 0              # stage train trains the models of a domain (variants x seeds) in this many processes (0: one per core, or up to twice that where equal rounds would leave a core idle: 9 models on 2 cores in 3; lvdiffusor.workers.balanced_workers); the same files with any number
