# The embedded default dataset built by `capslight-data synth` (make data).
root: data/synth
image_size: [240, 320]
num_queries: 500
sift_fraction: 0.9
batch_size: 4
num_workers: 0
augment: true
