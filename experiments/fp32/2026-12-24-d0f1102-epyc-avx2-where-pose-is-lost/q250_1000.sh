#!/bin/bash
# The 250-queries lever's checkpoint (../2026-12-24-80db9f1-epyc-avx2-queries-width/, 1557 steps in make train's
# budget) on the fresh 1000-pair draw, CAPS only: SIFT's per-pair results are those of
# ../2026-12-24-e0e7b9f-epyc-avx2-test1000/recipe1664_results.json (the same pairs, keypoints and RANSAC; SIFT is
# deterministic). The paired differences (q250_test1000_paired.json) were computed from the two per_pair tables
# with capslight.benchmarks.paired.paired_differences, groups = the scenes.
cd <clone>  # at d0f1102
capslight-eval benchmark=shards benchmark.root=<scratch>/test1000/test 'methods=[caps]' \
  ckpt=<scratch>/lev_q250/checkpoints/last.ckpt output_dir=<scratch>/e1000/q250 progress=false cache.enabled=false
