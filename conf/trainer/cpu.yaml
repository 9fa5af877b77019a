# Sized for a 2-core CPU: bf16 autocast + channels_last (about 3x on the backbone); ResNet-18, batch 4 at
# 240x320 runs about 1.35 s/step here, so 500 steps (~2 passes over the 1000 embedded pairs) take ~11 min.
accelerator: auto
devices: 1
precision: bf16-mixed
max_steps: 500
val_check_interval: 200
limit_val_batches: 8
log_every_n_steps: 10
