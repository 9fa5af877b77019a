# Sized for a 2-core CPU. precision=auto: bf16 autocast where the CPU has native bf16 (AVX512-BF16/AMX: with
# channels_last about 2.4x faster on the backbone's forward + backward), fp32 elsewhere (on an AVX2-only CPU bf16 is
# several times slower): capslight.training.precision, docs/results/precision.md.
accelerator: auto
devices: 1
precision: auto
max_steps: 500
val_check_interval: 200
limit_val_batches: 8
log_every_n_steps: 10
