name: resnet50
weights: null  # null | imagenet | /path/to/resnet50.pth
coarse_dim: 128
fine_dim: 128
