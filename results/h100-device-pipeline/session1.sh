#!/bin/bash
# Device session 1 for the device-resident pipeline (issue 8): equivalence on the GPU, NVRTC
# cache start-up, and timings of both pipelines on the same card in one call.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=$OUT; mkdir -p $R/runs
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
t() { local s=$(date +%s%N); "$@"; local rc=$?; echo "wall $(( ($(date +%s%N) - s) / 1000000 )) ms rc=$rc: $*"; }
tt() { grep -o '"total_time": [0-9.e-]*\|"fig_num": [0-9]*\|"saturated": [a-z]*\|"iterations": [0-9]*\|"added_fig_num": [0-9]*\|"voxel_removal_treshold": [0-9.]*' $1/results.json | sort -u | tr '\n' ' '; echo; }
# 1. equivalence: cpu == gpu device == gpu thesis, bit for bit
timeout 240 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -4 $R/gpu-equivalence.log
# 2. start-up: the first run compiles (cache miss), the second reads the cache
for i in 1 2; do t $B/polyrsa run --backend cuda --world 250 --quiet --out /tmp/w250-$i; tt /tmp/w250-$i; done 2>&1 | tee $R/startup.log
# 3. thesis case (defaults: 75^2, K 4096, T 0.9), both pipelines, twice
for p in thesis device thesis device; do t $B/polyrsa run --backend cuda --pipeline $p --quiet --out /tmp/tc-$p; tt /tmp/tc-$p; done 2>&1 | tee $R/thesis-case.log
cmp /tmp/tc-thesis/packing.csv /tmp/tc-device/packing.csv && echo "thesis case: same packing" | tee -a $R/thesis-case.log
# 4. default flags, device pipeline, larger worlds
for w in 250 333 500 1000 2000; do timeout 60 $B/polyrsa run --backend cuda --world $w --quiet --out /tmp/w$w >/dev/null 2>&1; echo "world $w rc=$? $(tt /tmp/w$w)"; done 2>&1 | tee $R/worlds.log
# 5. the 16-core CPU emulation, device pipeline, 1000^2 defaults (same packing as the GPU's)
timeout 150 $B/polyrsa run --backend cpu --world 1000 --voxel-cap $(grep -o '"voxel_num_treshold": [0-9.]*' /tmp/w1000/results.json | grep -o '[0-9]*' | head -1) --quiet --out /tmp/cpu1000 >/dev/null 2>&1; echo "cpu 1000 rc=$? $(tt /tmp/cpu1000)" | tee -a $R/worlds.log
cmp /tmp/cpu1000/packing.csv /tmp/w1000/packing.csv && echo "1000^2: cpu == gpu" | tee -a $R/worlds.log
# 6. the old bench point (1000^2, K 40960, T 0.98), both pipelines
for p in device thesis; do timeout 60 $B/polyrsa run --backend cuda --pipeline $p --world 1000 --added 40960 --threshold 0.98 --voxel-cap 64000000 --quiet --out /tmp/b1000-$p >/dev/null 2>&1; echo "1000 K40960 T0.98 $p rc=$? $(tt /tmp/b1000-$p)"; done 2>&1 | tee -a $R/worlds.log
cmp /tmp/b1000-device/packing.csv /tmp/b1000-thesis/packing.csv && echo "1000^2 K 40960: same packing" | tee -a $R/worlds.log
# 7. check of the 1000^2 default packing
timeout 100 $B/polyrsa check /tmp/w1000 --probes 200000 2>&1 | tee $R/check-1000.log
for d in /tmp/w250-1 /tmp/w333 /tmp/w500 /tmp/w1000 /tmp/w2000 /tmp/tc-device /tmp/tc-thesis /tmp/cpu1000 /tmp/b1000-device /tmp/b1000-thesis; do cp $d/results.json $R/runs/$(basename $d).json 2>/dev/null; done
cd $R && tar czf runs.tgz runs && rm -rf runs
