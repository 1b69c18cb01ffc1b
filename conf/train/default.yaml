# Training the score network (paper, appendix: Adam 2e-4, batch 16).
lr: 2.0e-4
batch_size: 16
epochs: 200             # upper bound; max_minutes caps the wall clock
warmup_steps: 200       # linear learning-rate warm-up
grad_clip: 1.0          # max global gradient norm
ema_decay: 0.999        # EMA weights are validated, sampled and saved
val_every: 1            # epochs between validation losses
val_repeats: 4          # fixed noise draws per validation scene
max_minutes: 3.0
checkpoint_every: 25    # epochs between atomic checkpoints (resume with `lvd train --resume`)
num_threads: 1          # torch threads for training; batch 16 gains nothing from more, and 1 is robust on a shared machine
