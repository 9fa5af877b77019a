#!/bin/bash
# The steering cells of this record, in the order they ran (five queues of one run, joined here), from a clone of
# the repository at d66f636 with `make setup` done. OUT is the scratch folder the cells write to.
set -x
export OMP_NUM_THREADS=1 WANDB_MODE=offline
OUT=${OUT:-<scratch>/steer}
E=".venv/bin/capslight-eval"
R=../shared/data
COMMON="benchmark.resize=640 benchmark.max_keypoints=1024 progress=false"
S5="method.steer_scales=[1,0.71,0.5,0.35,0.25] method.steer_canonical_size=2.6"
UP="method.steer_scales=[2,1.41,1,0.71,0.5,0.35,0.25] method.steer_canonical_size=5.2"
MID="method.steer_scales=[1.41,1,0.71,0.5,0.35,0.25] method.steer_canonical_size=3.7"
HP="$E benchmark=hpatches benchmark.root=$R/homography $COMMON"
pose() {  # pose <out-prefix> <args...>: both Strecha scenes
  local o=$1; shift
  for scene in strecha_fountain_p11 strecha_herz_jesus_p8; do
    $E benchmark=pose benchmark.root=$R/pose/$scene $COMMON "$@" output_dir=$o$scene
  done
}
sfm() { local o=$1; shift; $E benchmark=sfm benchmark.root=$R/sfm/sacre_coeur benchmark.seed=0 benchmark.num_seeds=5 $COMMON "$@" output_dir=$o; }

# r8 + s5 (STEER=1 at d66f636), CAPS and SIFT: shipped/
pose $OUT/shipped/pose_ 'methods=[caps,sift]' method.steer_rotation_bins=8 $S5
sfm $OUT/shipped/sfm_sacre_coeur 'methods=[caps,sift]' method.steer_rotation_bins=8 $S5
$HP 'methods=[caps,sift]' method.steer_rotation_bins=8 $S5 output_dir=$OUT/shipped/hpatches   # ran last
# HPatches of the other grids, CAPS only
$HP 'methods=[caps]' method.steer_rotation_bins=8 $UP output_dir=$OUT/hp_r8_up
$HP 'methods=[caps]' method.steer_rotation_bins=1 $S5 output_dir=$OUT/hp_r1_s5
$HP 'methods=[caps]' method.steer_rotation_bins=8 output_dir=$OUT/hp_r8_noscale
$HP 'methods=[caps]' method.steer_rotation_bins=12 $S5 output_dir=$OUT/hp_r12_s5
$HP 'methods=[caps]' method.steer_rotation_bins=1 $UP output_dir=$OUT/hp_r1_up
$HP 'methods=[caps]' method.steer_rotation_bins=8 $MID output_dir=$OUT/hp_r8_mid
# the upright sets
pose $OUT/pose_r8_noscale/ 'methods=[caps]' method.steer_rotation_bins=8
pose $OUT/pose_r1_s5/ 'methods=[caps]' method.steer_rotation_bins=1 $S5
pose $OUT/pose_r8_up/ 'methods=[caps]' method.steer_rotation_bins=8 $UP
sfm $OUT/sfm_r8_up 'methods=[caps]' method.steer_rotation_bins=8 $UP
pose $OUT/pose_r1_up/ 'methods=[caps]' method.steer_rotation_bins=1 $UP
sfm $OUT/sfm_r1_up 'methods=[caps]' method.steer_rotation_bins=1 $UP
# the rolled-and-zoomed checkpoint of rot2.sh (second clone), two threads, after its training: rot2/
export OMP_NUM_THREADS=2
CK=ckpt=<scratch>/rot2/run/checkpoints/last.ckpt
for r in 8 1; do
  $HP 'methods=[caps]' $CK method.steer_rotation_bins=$r $UP output_dir=$OUT/rot2/r${r}_up/hpatches
  pose $OUT/rot2/r${r}_up/pose_ 'methods=[caps]' $CK method.steer_rotation_bins=$r $UP
  sfm $OUT/rot2/r${r}_up/sfm_sacre_coeur 'methods=[caps]' $CK method.steer_rotation_bins=$r $UP
done
# steer_keep_upright=true (code 9b30d48) on the shipped weights, two threads: keep/
export OMP_NUM_THREADS=2
sfm $OUT/keep/sfm_sacre_coeur 'methods=[caps]' method.steer_rotation_bins=8 $UP method.steer_keep_upright=true
pose $OUT/keep/pose_ 'methods=[caps]' method.steer_rotation_bins=8 $UP method.steer_keep_upright=true
$HP 'methods=[caps]' method.steer_rotation_bins=8 $UP method.steer_keep_upright=true output_dir=$OUT/keep/hpatches
