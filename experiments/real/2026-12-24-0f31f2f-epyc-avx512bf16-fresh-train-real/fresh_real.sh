#!/bin/bash
# usage: fresh_real.sh NAME -- fresh clone of <repo> HEAD at <clone> (a sibling of the repository, so that ../shared resolves), then a timed `make train-real`
n=$1
rm -rf <clone>; git clone -q <repo> <clone>
cd <clone>; git log --oneline -1 > <scratch>/${n}_commit
s=$(date +%s)
make train-real > <scratch>/${n}.log 2>&1
echo "rc=$? wall=$(( $(date +%s) - s ))" > <scratch>/${n}_done
