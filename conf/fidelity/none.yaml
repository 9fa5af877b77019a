# @package _global_
# No switch flipped: capslight's defaults (the baseline job of experiment=fidelity).
