# @package _global_
# The baseline of the research sweeps (research=fidelity, research=levers): the default config with capslight's
# values on the four switches whose authors' value is the schema's default (capslight.config.reference:
# DEFAULT_IS_REFERENCE, CAPSLIGHT_VALUES), the config the sweeps' recorded tables were measured from
# (docs/results/fidelity.md, docs/results/levers.md). Listed before each sweep's own group, so that a job's item
# overrides it.
model:
  pair_batchnorm: joint
  matching:
    cycle: capslight
supervision:
  weight_norm: pair
data:
  query_pruning: exact
