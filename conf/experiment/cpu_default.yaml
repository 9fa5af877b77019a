# @package _global_
# What `make train` runs: the embedded dataset on a 2-core CPU.
experiment_name: cpu_default
