#!/bin/bash
# The shortest device call for issue 8 (when little device time is left): GPU == CPU for both
# pipelines, bit for bit; the thesis case on both pipelines; default-flag worlds 250^2 and
# 1000^2 on the device pipeline; the NVRTC cache's second start. Prints everything (no files).
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
t() { local s=$(date +%s%N); "$@"; local rc=$?; echo "wall $(( ($(date +%s%N) - s) / 1000000 )) ms rc=$rc: $*"; }
tt() { grep -o '"total_time": [0-9.e-]*\|"fig_num": [0-9]*\|"saturated": [a-z]*\|"iterations": [0-9]*' $1/results.json | sort -u | tr '\n' ' '; echo; }
timeout 70 $B/test-gpu --ignored --nocapture gpu_pipelines_equal 2>&1 | grep -E "GPU:|identical|test result|panicked|differ"
for p in thesis device thesis device; do t $B/polyrsa run --backend cuda --pipeline $p --force --quiet --out /tmp/tc-$p >/dev/null; tt /tmp/tc-$p; done
cmp /tmp/tc-thesis/packing.csv /tmp/tc-device/packing.csv && echo "thesis case: same packing"
for w in 250 333 1000; do t timeout 25 $B/polyrsa run --backend cuda --world $w --force --quiet --out /tmp/w$w >/dev/null; tt /tmp/w$w; done
timeout 20 $B/polyrsa run --backend cuda --pipeline thesis --world 1000 --voxel-cap $(grep -o '"voxel_num_treshold": [0-9.]*' /tmp/w1000/results.json | grep -o '[0-9]*' | head -1) --force --quiet --out /tmp/t1000 >/dev/null; echo "thesis pipeline 1000 rc=$? $(tt /tmp/t1000)"
timeout 30 $B/polyrsa run --backend cuda --world 2000 --force --quiet --out /tmp/w2000 >/dev/null; echo "2000 rc=$? $(tt /tmp/w2000)"
