checkpoint_monitor: val/epipolar_px
checkpoint_mode: min
save_last: true
save_top_k: 1
save_on_signal: true
max_consecutive_nonfinite: 5
