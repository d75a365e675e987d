#!/bin/bash
# One device call for issue 11 (--precision f32): f32 against f64 on the same card, both
# pipelines, bench sizes and bench scale, and theta_sat of 30 packings each of the thesis dimer
# and of disks in both precisions (same seeds and worlds). Writes $OUT/f32.tgz, kept on timeout.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/f32; mkdir -p $R; START=$(date +%s)
left() { [ $(( $(date +%s) - START )) -lt $1 ]; }
trap 'rm -f $R/*/packing*; tar czf $OUT/f32.tgz -C /tmp f32' EXIT
trap 'exit 143' TERM INT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
# warm both NVRTC cache entries first, so no bench below pays a compile
for p in f64 f32; do $B/polyrsa run --backend cuda --precision $p --world 20 --quiet --out /tmp/warm-$p > /dev/null 2>&1; done
for p in f64 f32; do for pipe in device thesis; do left 100 || break
  timeout 20 $B/polyrsa bench sizes --backend cuda --pipeline $pipe --precision $p --trials 1 --out $R/sizes-$pipe-$p > $R/sizes-$pipe-$p.log 2>&1
  echo "sizes $pipe $p rc=$?"; tail -2 $R/sizes-$pipe-$p.log; done; done
for p in f64 f32; do left 230 || break
  timeout 70 $B/polyrsa bench scale --backend cuda --precision $p --worlds 100,250,500,1000,3162 --thesis-seconds 4 --trials 1 --probes 2000 --out $R/scale-$p > $R/scale-$p.log 2>&1
  echo "scale $p rc=$?"; cat $R/scale-$p/results_scale.csv 2>/dev/null; done
for s in dimer_x05:75 disk:200; do for p in f64 f32; do left 330 || break
  timeout 40 $B/polyrsa run --backend cuda --precision $p --shape ${s%:*} --world ${s#*:} --collectors 30 --quiet --out $R/theta-${s%:*}-$p > $R/theta-${s%:*}-$p.log 2>&1
  echo "theta ${s%:*} ${s#*:}^2 $p rc=$? $(tail -1 $R/theta-${s%:*}-$p.log)"; done; done 2>&1 | tee $R/theta.txt
echo "total $(( $(date +%s) - START )) s"
