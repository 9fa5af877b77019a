#!/bin/bash
# usage: fresh_capped.sh NAME [ARGS] -- fresh clone of <repo> HEAD at <scratch-parent>/NAME (a sibling of ../shared), then a timed `make train` with
# the CPU kernels capped at AVX2 (the AVX2-only EPYC's stand-in), ARGS passed
n=$1; args=$2
export ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2
rm -rf <clone>; git clone -q <repo> <clone>
cd <clone>; git log --oneline -1 > <scratch>/${n}_commit
s=$(date +%s)
if [ -n "$args" ]; then make train ARGS="$args" > <scratch>/${n}.log 2>&1; else make train > <scratch>/${n}.log 2>&1; fi
echo "rc=$? wall=$(( $(date +%s) - s ))" > <scratch>/${n}_done
