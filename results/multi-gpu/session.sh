#!/bin/bash
# Issue 13, one device call on a host with N >= 2 GPUs (nvidia-h100-x2 or larger): a series of
# default thesis-dimer packings at 250^2 and 1000^2 cells on GPU 0 alone and on all N GPUs
# (--devices all), collectors per second for each and their ratio (target >= 0.9 N), the
# packing files of both compared byte for byte, and shards of the same series merged with
# `polyrsa merge` (Slurm itself is not there). Not run yet: no multi-GPU kind has been lent.
# Writes $OUT/multi-gpu.tgz. Binaries: as results/h100-device-pipeline/README.md says.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/multi-gpu; mkdir -p $R
trap 'tar czf $OUT/multi-gpu.tgz -C /tmp multi-gpu' EXIT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
n=$(wc -l < $R/device.txt)
$B/polyrsa run --backend cuda --world 20 --quiet --force --out /tmp/warm > /dev/null 2>&1
rate() { python3 -c "print('%.2f' % ($1 / ($2 / 1e9)))"; }
for wc in 250:$((40 * n)) 1000:$((4 * n)); do w=${wc%:*}; c=${wc#*:}
  for d in 0 all; do rm -rf /tmp/s-$w-$d; s=$(date +%s%N)
    timeout 240 $B/polyrsa run --backend cuda --devices $d --world $w --collectors $c --quiet --out /tmp/s-$w-$d > $R/series-$w-$d.log 2>&1; rc=$?
    ns=$(( $(date +%s%N) - s )); echo "world $w, $c collectors, --devices $d: rc=$rc $(( ns / 1000000 )) ms, $(rate $c $ns) collectors/s"
  done
  same=1; for f in /tmp/s-$w-0/packing_*.csv; do cmp -s $f /tmp/s-$w-all/$(basename $f) || same=0; done
  echo "world $w: packing files of 1 GPU and $n GPUs identical: $same"
  # the same series as N shards, one per GPU (CUDA_VISIBLE_DEVICES), merged
  for i in $(seq 1 $n); do CUDA_VISIBLE_DEVICES=$((i - 1)) $B/polyrsa run --backend cuda --world $w --collectors $c --shard $i/$n --quiet --out /tmp/sh-$w/$i > /dev/null 2>&1 & done; wait
  $B/polyrsa merge /tmp/sh-$w/*/ --out /tmp/m-$w > $R/merge-$w.log 2>&1
  same=1; for f in /tmp/s-$w-0/packing_*.csv; do cmp -s $f /tmp/m-$w/$(basename $f) || same=0; done
  echo "world $w: merged shards identical to one run: $same"
done 2>&1 | tee $R/series.txt
