# MegaDepth shards made with `capslight-data megadepth` (the paper's training data).
root: data/megadepth
image_size: [480, 640]
num_queries: 500
sift_fraction: 0.9
batch_size: 6
num_workers: 8
augment: true
max_rotation_deg: 80.0
