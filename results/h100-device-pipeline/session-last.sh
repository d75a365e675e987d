#!/bin/bash
# Not yet run (the 2026-12-17 session's device time ran out before a machine started): where
# the thesis pipeline's small packings spend the time they lose to 6d79a57, stage by stage,
# with the final code (polyrsa, as in session-rental.sh), on one card, in about 200 s:
#   1. GPU equivalence of the final code (CPU == GPU, both pipelines x precisions);
#   2. the thesis case, three times each, with the thesis pipeline's time per stage;
#      the small configurations of session-small.sh and the sweep's slowest (world 100,
#      K 512, T 0.1), seeds 0 and 1;
#   3. bench sweep (trials 2) of the thesis pipeline, polyrsa against 6d79a57;
#   4. world 1000 with the defaults: both pipelines;
#   5. bench sizes of the thesis pipeline, each binary once.
# Everything is written under $OUT as it goes, so a cut call still returns what ran.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; export R=$OUT/last; mkdir -p $R/runs; START=$(date +%s)
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
timeout 150 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -n 3 $R/gpu-equivalence.log
for b in polyrsa polyrsa-6d79a57; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
{ for i in 1 2 3; do for b in polyrsa-6d79a57 polyrsa; do
    p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis"); rm -rf /tmp/tc; $B/$b run --backend cuda $p --quiet --out /tmp/tc > /dev/null 2>&1
    echo "thesis case, thesis pipeline, $b: $(tt /tmp/tc)"; cp /tmp/tc/results.json $R/runs/tc-$b-$i.json; done
    rm -rf /tmp/tc; $B/polyrsa run --backend cuda --quiet --out /tmp/tc > /dev/null 2>&1; echo "thesis case, device pipeline, polyrsa: $(tt /tmp/tc)"; done
  python3 - <<'PY'
import json, os, glob
for f in sorted(glob.glob(os.environ['R'] + '/runs/tc-*.json')):
    its = json.load(open(f))['runs'][0]['iterations']
    stages = ['generation', 'reject_vs_existing', 'reject_vs_new', 'split_voxels', 'reject_voxels', 'iteration']
    sums = {s: sum(it['timers'][s] for it in its) * 1e3 for s in stages}
    print(os.path.basename(f), len(its), 'iterations;', ', '.join('%s %.2f ms' % kv for kv in sums.items()))
PY
  for c in "50 4096 0.5" "25 512 0.3" "50 512 0.7" "100 512 0.1"; do set -- $c; for seed in 0 1; do
    for b in polyrsa-6d79a57 polyrsa; do
      if [ $b = polyrsa-6d79a57 ]; then f="--voxel-cap 1000000"; else f="--voxel-cap 8000000 --pipeline thesis"; fi
      rm -rf /tmp/o; timeout 30 $B/$b run --backend cuda --world $1 --added $2 --threshold $3 --seed $seed $f --quiet --out /tmp/o > /dev/null 2>&1
      echo "world $1 K $2 T $3 seed $seed, $b: $(tt /tmp/o)"; done; done; done
} 2>&1 | tee $R/cases.txt
for b in polyrsa-6d79a57 polyrsa; do p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis"); s=$(date +%s)
  timeout 75 $B/$b bench sweep --backend cuda $p --trials 2 --out /tmp/sweep-$b > $R/sweep-$b.log 2>&1; echo "bench sweep $b rc=$? $(( $(date +%s) - s )) s"; cp /tmp/sweep-$b/runs.csv $R/sweep-$b.csv; done 2>&1 | tee $R/sweep.txt
python3 results/h100-device-pipeline/compare_sweeps.py $R/sweep-polyrsa-6d79a57.csv $R/sweep-polyrsa.csv 2>&1 | tee -a $R/sweep.txt
for p in thesis device; do rm -rf /tmp/o; timeout 30 $B/polyrsa run --backend cuda --world 1000 --pipeline $p --quiet --out /tmp/o > /dev/null 2>&1; echo "world 1000 defaults, $p pipeline, polyrsa: rc=$? $(tt /tmp/o)"; done 2>&1 | tee $R/w1000.txt
for b in polyrsa-6d79a57 polyrsa; do p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis")
  timeout 25 $B/$b bench sizes --backend cuda $p --trials 1 --out /tmp/sizes-$b > $R/sizes-$b.log 2>&1; echo "bench sizes $b rc=$?"; cat $R/sizes-$b.log; done 2>&1 | tee $R/sizes.txt
echo "total $(( $(date +%s) - START )) s" | tee $R/total.txt
