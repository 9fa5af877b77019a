# Exhaustive mutual-NN matching + pycolmap verification and incremental mapping (ETH benchmark columns).
name: sfm
min_num_matches: 15
gt_model: null
