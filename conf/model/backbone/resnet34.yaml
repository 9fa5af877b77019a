name: resnet34
weights: null  # null | imagenet | /path/to/resnet34.pth
coarse_dim: 128
fine_dim: 128
