# @package _global_
# No lever: the sweep's baseline, conf/research/baseline/capslight_values.yaml (the baseline job of research=levers;
# the same run as research=fidelity's `none`).
