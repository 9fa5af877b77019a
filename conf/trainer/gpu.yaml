accelerator: gpu
devices: 1
precision: auto  # bf16-mixed on Ampere and later, 16-mixed on older GPUs (capslight.training.precision)
max_steps: 200000
val_check_interval: 5000
limit_val_batches: 50
log_every_n_steps: 50
