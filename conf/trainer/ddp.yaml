# Multi-GPU / multi-node through Lightning DDP. On a CPU machine: trainer.accelerator=cpu trainer.devices=2.
accelerator: auto
devices: auto
num_nodes: 1
strategy: ddp
precision: auto  # bf16-mixed on Ampere and later, 16-mixed on older GPUs (capslight.training.precision)
