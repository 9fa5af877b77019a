# @package _global_
# No switch flipped: the sweep's baseline, conf/research/baseline/capslight_values.yaml (the baseline job of
# research=fidelity).
