# @package _global_
# No lever: the CPU default (the baseline job of experiment=levers; the same run as experiment=fidelity's `none`).
