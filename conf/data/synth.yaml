# The embedded default dataset built by `capslight-data synth` (make data).
root: data/synth
image_size: [240, 320]
num_queries: 500
sift_fraction: 0.9
batch_size: 4
num_workers: 0
# No colour jitter on the embedded data: its pairs already differ in illumination, gamma, noise and blur (rendered
# in), and the paper's strong jitter (brightness/contrast/saturation 1, hue 0.4; still the schema default and
# data=megadepth's) halved what a 500-step CPU run learns: test MMA@1/3/5 5.5/7.4/9.3 with it, 10.4/14.8/18.8
# without. data.augment=true turns it back on.
augment: false
