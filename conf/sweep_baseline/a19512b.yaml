# @package _global_
# The baseline of the issue 9 and issue 10 sweeps (experiment=fidelity, experiment=levers): the CPU default they
# were measured from (commit a19512b), i.e. capslight's values on the four switches that the fidelity sweep then
# made the default (capslight.config.DEFAULT_IS_REFERENCE / CAPSLIGHT_VALUES), so their tables reproduce. Listed
# before each sweep's own group, so that a job's item overrides it.
model:
  pair_batchnorm: joint
  matching:
    cycle: capslight
supervision:
  weight_norm: pair
data:
  query_pruning: exact
