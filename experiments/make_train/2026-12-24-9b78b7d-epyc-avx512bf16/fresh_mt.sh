#!/bin/bash
# usage: fresh_mt.sh NAME [ARGS] -- fresh clone of <repo> HEAD at <clone> (a sibling of the repository, so that ../shared resolves), then a timed `make train` (ARGS passed)
n=$1; args=$2
rm -rf <clone>; git clone -q <repo> <clone>
cd <clone>; git log --oneline -1 > <scratch>/${n}_commit

s=$(date +%s)
if [ -n "$args" ]; then make train ARGS="$args" > <scratch>/${n}.log 2>&1; else make train > <scratch>/${n}.log 2>&1; fi
echo "rc=$? wall=$(( $(date +%s) - s ))" > <scratch>/${n}_done
