lr: 2.0e-4
batch_size: 16
epochs: 200
warmup_steps: 200
grad_clip: 1.0
ema_decay: 0.999
val_every: 1
max_minutes: 3.0
