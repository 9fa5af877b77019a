name: resnet18
weights: null  # null | imagenet | /path/to/resnet18.pth
coarse_dim: 128
fine_dim: 128
