#!/bin/bash
# The short device call for issue 8 (when little device time is left, ~4 min): GPU == CPU for
# both pipelines, bit for bit; NVRTC cache start-up; the thesis case on both pipelines;
# default-flag worlds 250^2 to 3162^2 on the device pipeline; the 1000^2 packing on the 16-core
# CPU emulation (same packing); the thesis pipeline at 1000^2; f32 against f64 at 1000^2 and
# 3162^2 (issue 11); two workers on one GPU (issue 12). Prints everything (no files).
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; START=$(date +%s)
left() { [ $(( $(date +%s) - START )) -lt $1 ]; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
t() { local s=$(date +%s%N); "$@"; local rc=$?; echo "wall $(( ($(date +%s%N) - s) / 1000000 )) ms rc=$rc: $*"; }
tt() { grep -o '"total_time": [0-9.e-]*\|"fig_num": [0-9]*\|"saturated": [a-z]*\|"iterations": [0-9]*\|"added_fig_num": [0-9]*\|"voxel_num_treshold": [0-9.e+]*' $1/results.json | sort -u | tr '\n' ' '; echo; }
timeout 100 $B/test-gpu --ignored --nocapture gpu_pipelines_equal 2>&1 | grep -E "GPU:|identical|test result|panicked|differ|equal" | tail -14
for i in 1 2; do t $B/polyrsa run --backend cuda --world 250 --force --quiet --out /tmp/w250 >/dev/null; tt /tmp/w250; done
for p in thesis device thesis device; do t $B/polyrsa run --backend cuda --pipeline $p --force --quiet --out /tmp/tc-$p >/dev/null; tt /tmp/tc-$p; done
cmp /tmp/tc-thesis/packing.csv /tmp/tc-device/packing.csv && echo "thesis case: same packing on both pipelines"
for wt in 333:10 1000:20 3162:40; do w=${wt%:*}; left 200 || break; t timeout ${wt#*:} $B/polyrsa run --backend cuda --world $w --force --quiet --out /tmp/w$w >/dev/null; tt /tmp/w$w; done
cap=$(grep -o '"voxel_num_treshold": [0-9.e+]*' /tmp/w1000/results.json | grep -o '[0-9.e+]*$' | head -1)
left 230 && { t timeout 40 $B/polyrsa run --backend cpu --world 1000 --voxel-cap ${cap%.0} --force --quiet --out /tmp/c1000 >/dev/null; tt /tmp/c1000; cmp /tmp/c1000/packing.csv /tmp/w1000/packing.csv && echo "1000^2: 16-core CPU == GPU, same packing"; }
left 260 && { t timeout 25 $B/polyrsa run --backend cuda --pipeline thesis --world 1000 --voxel-cap ${cap%.0} --force --quiet --out /tmp/t1000 >/dev/null; tt /tmp/t1000; cmp /tmp/t1000/packing.csv /tmp/w1000/packing.csv && echo "1000^2: thesis pipeline == device pipeline"; }
left 285 && timeout 15 $B/polyrsa check /tmp/w1000 --probes 100000 | tail -2
for wt in 1000:20 3162:40; do w=${wt%:*}; left 330 || break; t timeout ${wt#*:} $B/polyrsa run --backend cuda --precision f32 --world $w --force --quiet --out /tmp/f$w >/dev/null; tt /tmp/f$w; done
left 345 && timeout 15 $B/polyrsa check /tmp/f1000 --probes 100000 | tail -2
left 360 && timeout 40 $B/test-gpu --ignored --nocapture gpu_two_workers 2>&1 | grep -E "devices|test result|panicked" | tail -3
echo "total $(( $(date +%s) - START )) s"
