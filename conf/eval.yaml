# Primary config of `capslight-eval`: `capslight-eval benchmark=hpatches benchmark.root=PATH method=sift`.
# The schema (capslight.benchmarks.config.EvalConfig) comes first so that every group is typed.
defaults:
  - eval_schema
  - benchmark: hpatches
  - method: sift
  - matcher: mnn  # mnn | ratio | lightglue (method=disk|aliked) | caps_soft (method=caps)
  - _self_

hydra:
  run:
    dir: outputs/eval/${benchmark.name}/${now:%Y-%m-%d_%H-%M-%S-%f}
  sweep:
    dir: outputs/eval/${benchmark.name}/multirun_${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${method.name}
  job:
    chdir: false
