# Sized for a 2-core CPU: bf16 autocast + channels_last (about 3x on the backbone).
accelerator: auto
devices: 1
precision: bf16-mixed
max_steps: 2000
val_check_interval: 500
limit_val_batches: 8
log_every_n_steps: 10
