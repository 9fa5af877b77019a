# @package _global_
# The baseline of the fidelity and lever sweeps (experiment=fidelity, experiment=levers): the CPU default they
# are measured from (commit a19512b), i.e. capslight's values on the four switches whose authors' value is the
# schema's default (capslight.config.DEFAULT_IS_REFERENCE / CAPSLIGHT_VALUES), so their tables reproduce. Listed
# before each sweep's own group, so that a job's item overrides it.
model:
  pair_batchnorm: joint
  matching:
    cycle: capslight
supervision:
  weight_norm: pair
data:
  query_pruning: exact
