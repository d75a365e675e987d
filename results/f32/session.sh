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
# issue 8: the thesis pipeline must not get worse. The binary of 6d79a57 (the H100 measurements
# of results/h100/, before the device pipeline) against this one, same card, same call
O=$B/polyrsa-6d79a57
if [ -x $O ]; then for i in 1 2; do
  timeout 20 $O bench sizes --backend cuda --trials 1 --out $R/sizes-6d79a57-$i > $R/sizes-6d79a57-$i.log 2>&1; echo "sizes 6d79a57 rc=$?"; tail -2 $R/sizes-6d79a57-$i.log
  timeout 20 $B/polyrsa bench sizes --backend cuda --pipeline thesis --trials 1 --out $R/sizes-thesis-now-$i > $R/sizes-thesis-now-$i.log 2>&1; echo "sizes thesis now rc=$?"; tail -2 $R/sizes-thesis-now-$i.log
  for b in "$O run" "$B/polyrsa run --pipeline thesis" "$B/polyrsa run --pipeline device"; do $b --backend cuda --force --quiet --out /tmp/tc > /dev/null 2>&1; echo "thesis case $b: $(grep -o '"total_time": [0-9.]*' /tmp/tc/results.json | tail -1)"; done
done 2>&1 | tee $R/thesis-regression.txt; fi
for p in f64 f32; do for pipe in device thesis; do left 130 || break
  timeout 20 $B/polyrsa bench sizes --backend cuda --pipeline $pipe --precision $p --trials 1 --out $R/sizes-$pipe-$p > $R/sizes-$pipe-$p.log 2>&1
  echo "sizes $pipe $p rc=$?"; tail -2 $R/sizes-$pipe-$p.log; done; done
for p in f64 f32; do left 230 || break
  timeout 70 $B/polyrsa bench scale --backend cuda --precision $p --worlds 100,250,500,1000,3162 --thesis-seconds 4 --trials 1 --probes 2000 --out $R/scale-$p > $R/scale-$p.log 2>&1
  echo "scale $p rc=$?"; cat $R/scale-$p/results_scale.csv 2>/dev/null; done
for s in dimer_x05:75 disk:200; do for p in f64 f32; do left 330 || break
  timeout 40 $B/polyrsa run --backend cuda --precision $p --shape ${s%:*} --world ${s#*:} --collectors 30 --quiet --out $R/theta-${s%:*}-$p > $R/theta-${s%:*}-$p.log 2>&1
  echo "theta ${s%:*} ${s#*:}^2 $p rc=$? $(tail -1 $R/theta-${s%:*}-$p.log)"; done; done 2>&1 | tee $R/theta.txt
# issue 12: what a checkpoint costs on a 3162^2 packing (default 300 s: none in a run this
# short; every 0.5 s: several, so the cost of one is measured and its share at 300 s follows)
for c in 300 0.5; do left 360 || break
  timeout 30 $B/polyrsa run --backend cuda --world 3162 --checkpoint-seconds $c --quiet --out /tmp/ck-$c > $R/checkpoint-$c.log 2>&1
  echo "checkpoint-seconds $c rc=$? $(grep -o '"total_time": [0-9.]*' /tmp/ck-$c/results.json | tail -1)"; done 2>&1 | tee $R/checkpoint.txt
# issue 8 start-up: a bare CUDA context (cuInit + primary context + a 1-byte alloc), timed by
# itself, against polyrsa's whole wall clock on a tiny run
cat > /tmp/ctx.c <<'C'
#include <cuda.h>
#include <stdio.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(void) { double t0 = now(); CUdevice d; CUcontext c; CUdeviceptr p;
  cuInit(0); double t1 = now(); cuDeviceGet(&d, 0); cuDevicePrimaryCtxRetain(&c, d); cuCtxSetCurrent(c);
  double t2 = now(); cuMemAlloc(&p, 1); double t3 = now();
  printf("cuInit %.1f ms, primary context %.1f ms, first alloc %.1f ms\n", 1e3 * (t1 - t0), 1e3 * (t2 - t1), 1e3 * (t3 - t2)); return 0; }
C
if left 390 && /usr/local/cuda/bin/nvcc -o /tmp/ctx /tmp/ctx.c -lcuda 2>> $R/startup.txt; then
  for i in 1 2; do /tmp/ctx; done 2>&1 | tee -a $R/startup.txt
  for b in cpu cuda cuda; do s=$(date +%s%N); $B/polyrsa run --backend $b --world 10 --quiet --force --out /tmp/tiny > /dev/null 2>&1
    echo "polyrsa --backend $b --world 10: wall $(( ($(date +%s%N) - s) / 1000000 )) ms, $(grep -o '"total_time": [0-9.]*' /tmp/tiny/results.json | tail -1)"; done 2>&1 | tee -a $R/startup.txt; fi
# where a cached run's start-up goes: file opens (libcuda, libnvrtc, the cache entry, the
# output) with timestamps relative to the previous line
command -v strace > /dev/null && left 400 && strace -f -r -e trace=openat,execve -o $R/startup-strace.txt $B/polyrsa run --backend cuda --world 10 --quiet --force --out /tmp/tiny > /dev/null 2>&1 && grep -v ENOENT $R/startup-strace.txt | awk '$2 > 0.005' | head -40 | tee -a $R/startup.txt
# issue 8, thesis case <= 10 ms: where its 13 ms go (kernels, copies, API calls), if nsys is here
N=$(command -v nsys || ls /usr/local/cuda/bin/nsys 2>/dev/null | head -1)
[ -n "$N" ] && left 430 && timeout 60 $N profile --stats=true -o /tmp/tc-prof --force-overwrite true $B/polyrsa run --backend cuda --force --quiet --out /tmp/tcp > $R/thesis-case-nsys.txt 2>&1; echo "nsys rc=$?"
echo "total $(( $(date +%s) - START )) s"
