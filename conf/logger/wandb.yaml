name: wandb
project: capslight
offline: true  # set logger.offline=false to stream to a W&B server; offline runs sync with `wandb sync`
figure_every_n_steps: 500
