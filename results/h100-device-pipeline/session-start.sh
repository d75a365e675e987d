#!/bin/bash
# A short device call: the thesis case and 3162^2 with the starting state file that stores no
# voxels (polyrsa) against the build before it (polyrsa-lb), alternating on one card, traced.
# Writes $OUT/start.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/start; mkdir -p $R
trap 'tar czf $OUT/start.tgz -C /tmp start' EXIT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
for b in polyrsa polyrsa-lb; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
{ for i in 1 2 3 4; do for b in polyrsa-lb polyrsa; do rm -rf /tmp/tc; POLYRSA_TRACE=1 $B/$b run --backend cuda --quiet --out /tmp/tc > /tmp/tc.log 2>&1
    echo "thesis case, $b: $(tt /tmp/tc); $(grep -o 'trace [0-9.]* ms [a-z ]*' /tmp/tc.log | sed 's/trace //' | tr '\n' ';')"; done; done
  for b in polyrsa-lb polyrsa; do rm -rf /tmp/w; timeout 30 $B/$b run --backend cuda --world 3162 --quiet --out /tmp/w > /dev/null 2>&1; echo "world 3162, $b: $(tt /tmp/w)"; done
} 2>&1 | tee $R/start.txt
