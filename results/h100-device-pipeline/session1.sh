#!/bin/bash
# Device session 1 for the device-resident pipeline (issue 8): equivalence on the GPU, NVRTC
# cache start-up, and timings of both pipelines on the same card in one call.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=$OUT; mkdir -p $R/runs
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
t() { local s=$(date +%s%N); "$@"; local rc=$?; echo "wall $(( ($(date +%s%N) - s) / 1000000 )) ms rc=$rc: $*"; }
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; grep -o '"fig_num": [0-9]*' $1/results.json | tail -1; grep -o '"saturated": [a-z]*' $1/results.json | tail -1; }
# 1. equivalence: cpu == gpu device == gpu thesis, bit for bit
timeout 300 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -5 $R/gpu-equivalence.log
# 2. start-up: first run compiles (cache miss), second reads the cache
for i in 1 2; do t $B/polyrsa run --backend cuda --world 250 --quiet --out /tmp/w250-$i; tt /tmp/w250-$i; done 2>&1 | tee $R/startup.log
# 3. thesis case, both pipelines
for p in thesis device thesis device; do t $B/polyrsa run --backend cuda --pipeline $p --quiet --out /tmp/tc-$p; tt /tmp/tc-$p; done 2>&1 | tee $R/thesis-case.log
cmp /tmp/tc-thesis/packing.csv /tmp/tc-device/packing.csv && echo "thesis case: same packing" | tee -a $R/thesis-case.log
# 4. larger worlds, device pipeline, K choices
for w in 250 333 1000; do for k in 40960 262144 1048576; do
  timeout 120 $B/polyrsa run --backend cuda --world $w --added $k --voxel-cap 400000000 --quiet --out /tmp/w$w-k$k > /dev/null 2>&1; echo "world $w K $k rc=$? $(tt /tmp/w$w-k$k | tr '\n' ' ')"
done; done 2>&1 | tee $R/worlds.log
# 5. the old bench point, both pipelines: 1000^2, K 40960, T 0.98
for p in device thesis; do timeout 120 $B/polyrsa run --backend cuda --pipeline $p --world 1000 --added 40960 --threshold 0.98 --voxel-cap 64000000 --quiet --out /tmp/b1000-$p >/dev/null 2>&1; echo "1000 K40960 T0.98 $p rc=$? $(tt /tmp/b1000-$p | tr '\n' ' ')"; done 2>&1 | tee -a $R/worlds.log
cmp /tmp/b1000-device/packing.csv /tmp/b1000-thesis/packing.csv && echo "1000^2: same packing" | tee -a $R/worlds.log
# 6. 16-core CPU emulation, device pipeline, 1000^2 K 262144
timeout 150 $B/polyrsa run --backend cpu --world 1000 --added 262144 --voxel-cap 400000000 --quiet --out /tmp/cpu1000 >/dev/null 2>&1; echo "cpu 1000 K 262144 rc=$? $(tt /tmp/cpu1000 | tr '\n' ' ')" | tee -a $R/worlds.log
cmp /tmp/cpu1000/packing.csv /tmp/w1000-k262144/packing.csv && echo "1000^2 K 262144: cpu == gpu" | tee -a $R/worlds.log
# 7. check of the large packing
timeout 100 $B/polyrsa check /tmp/w1000-k262144 --probes 200000 2>&1 | tee $R/check-1000.log
for d in /tmp/w*-k* /tmp/tc-device /tmp/b1000-*; do cp $d/results.json $R/runs/$(basename $d).json 2>/dev/null; done
cd $R && tar czf runs.tgz runs && rm -rf runs
