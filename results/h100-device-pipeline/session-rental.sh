#!/bin/bash
# One device call: the thesis pipeline's staging memory locked only once pageable copies have
# paid for it (polyrsa), against locking at every growth (polyrsa-47923ce), b4a853c
# (pageable) and 6d79a57 (before the device pipeline), on one card:
#   1. GPU equivalence of the final code (CPU == GPU, both pipelines x precisions) and --devices 0,0;
#   2. the thesis case, twice each; the three small configurations of session-small.sh and
#      the sweep's slowest (world 100, K 512, T 0.1), each binary;
#   3. bench sizes and bench sweep (trials 2) of the thesis pipeline, polyrsa against 6d79a57;
#   4. the thesis pipeline at 1000^2 with the defaults, polyrsa against 47923ce.
# Writes $OUT/rental.tgz. (The call that ran compared the sweeps with an inline copy of
# compare_sweeps.py, without its stage sums.)
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/rental${TAG}; mkdir -p $R/runs; START=$(date +%s)
trap 'rm -f $R/*/results.json; tar czf $OUT/rental${TAG}.tgz -C /tmp rental${TAG}' EXIT
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
timeout 150 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -3 $R/gpu-equivalence.log
timeout 40 $B/test-gpu --ignored --nocapture gpu_two_workers > $R/gpu-devices-0-0.log 2>&1; echo "devices 0,0 rc=$?"; tail -2 $R/gpu-devices-0-0.log
for b in polyrsa polyrsa-47923ce polyrsa-b4a853c polyrsa-6d79a57; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
{ for i in 1 2; do for b in polyrsa-6d79a57 polyrsa-47923ce polyrsa; do
    p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis"); rm -rf /tmp/tc; $B/$b run --backend cuda $p --quiet --out /tmp/tc > /dev/null 2>&1
    echo "thesis case, thesis pipeline, $b: $(tt /tmp/tc)"; done
    rm -rf /tmp/tc; $B/polyrsa run --backend cuda --quiet --out /tmp/tc > /dev/null 2>&1; echo "thesis case, device pipeline, polyrsa: $(tt /tmp/tc)"; done
  for c in "50 4096 0.5" "25 512 0.3" "50 512 0.7" "100 512 0.1"; do set -- $c; for seed in 0 1; do
    for b in polyrsa-6d79a57 polyrsa-b4a853c polyrsa-47923ce polyrsa; do
      if [ $b = polyrsa-6d79a57 ]; then f="--voxel-cap 1000000"; else f="--voxel-cap 8000000 --pipeline thesis"; fi
      rm -rf /tmp/o; timeout 30 $B/$b run --backend cuda --world $1 --added $2 --threshold $3 --seed $seed $f --quiet --out /tmp/o > /dev/null 2>&1
      echo "world $1 K $2 T $3 seed $seed, $b: $(tt /tmp/o)"; done; done; done
} 2>&1 | tee $R/cases.txt
for b in polyrsa-6d79a57 polyrsa; do p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis")
  timeout 25 $B/$b bench sizes --backend cuda $p --trials 1 --out $R/sizes-$b > $R/sizes-$b.log 2>&1; echo "bench sizes $b rc=$?"; cat $R/sizes-$b.log; done 2>&1 | tee $R/sizes.txt
for b in polyrsa-6d79a57 polyrsa; do p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis"); s=$(date +%s)
  timeout 120 $B/$b bench sweep --backend cuda $p --trials 2 --out $R/sweep-$b > $R/sweep-$b.log 2>&1; echo "bench sweep $b rc=$? $(( $(date +%s) - s )) s"; done 2>&1 | tee $R/sweep.txt
python3 results/h100-device-pipeline/compare_sweeps.py $R/sweep-polyrsa-6d79a57/runs.csv $R/sweep-polyrsa/runs.csv 2>&1 | tee -a $R/sweep.txt
for b in polyrsa-47923ce polyrsa; do rm -rf /tmp/o; timeout 30 $B/$b run --backend cuda --world 1000 --pipeline thesis --quiet --out /tmp/o > /dev/null 2>&1; echo "world 1000 defaults, thesis pipeline, $b: rc=$? $(tt /tmp/o)"; done 2>&1 | tee $R/w1000.txt
echo "total $(( $(date +%s) - START )) s"
