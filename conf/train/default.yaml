# Training the score network (paper, appendix: Adam 2e-4, batch 16).
lr: 2.0e-4
batch_size: 16
steps: 24000            # optimizer steps; the first of steps / epochs / max_minutes / plateau ends training
epochs: 2000
max_minutes: 15.0       # a safety cap only: steps and the plateau end training, so runs do not depend on machine load
patience_steps: 3000    # the plateau: stop when the val loss has not improved for this many steps (0: never)
warmup_steps: 200       # linear learning-rate warm-up
grad_clip: 1.0          # max global gradient norm
ema_decay: 0.999        # EMA weights are validated, sampled and saved
val_every_steps: 250    # one validation and one row of the loss curve per this many steps
val_repeats: 4          # fixed noise draws per validation scene
keep_best: true         # save the EMA weights of the best validation loss (small sets overfit)
checkpoint_every_s: 30  # seconds between atomic checkpoints (resume with `lvd train --resume`)
num_threads: 1          # torch threads for training; batch 16 gains nothing from more, and 1 is robust on a shared machine
