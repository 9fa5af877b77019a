# "Triplet loss" baseline (Sec. 4.3): UCN-style hardest-negative triplet loss on the same descriptors.
name: triplet
terms:
  triplet: 1.0
reweight: false
triplet_margin: 1.0
triplet_neg_radius_px: 16.0
