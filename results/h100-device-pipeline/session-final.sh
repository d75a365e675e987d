#!/bin/bash
# One device call, on one card, ordered for a session whose calls are scarce: the thesis
# pipeline's copies through page-locked memory and its host squash on all cores (polyrsa),
# against the session's start (polyrsa-b4a853c) and before the device pipeline (polyrsa-6d79a57):
#   1. GPU equivalence (both pipelines x precisions, CPU == GPU bit for bit) and --devices 0,0;
#   2. the thesis case (75^2, K 4096, T 0.9), twice each; the slowest sweep configuration;
#   3. the thesis pipeline: bench sizes, each binary once;
#   4. bench scale (both pipelines, 2 trials, the thesis pipeline stopped after 20 s);
#      then bench sweep (trials 2) of the thesis pipeline and the device pipeline's;
#   5. default packings of every builtin shape on the GPU, seeds from 20000 (stall scan);
#   6. the device pipeline's K: 1, 2, 4 and 8 candidates per cell (multiples of 4096, T auto) at
#      100^2, 250^2, 1000^2 and 3162^2 cells, seeds 0 and 1.
# Parts are skipped once the call nears $LIMIT seconds (default 590). Writes $OUT/final.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
L=${LIMIT:-590}; B=.device-bin; P=polyrsa-b4a853c; R=/tmp/final; mkdir -p $R/runs; START=$(date +%s)
left() { [ $(( $(date +%s) - START )) -lt $1 ]; }
rem() { echo $(( L - ($(date +%s) - START) )); }
trap 'rm -rf $R/scan; rm -f $R/*/packing* $R/*/results.json; tar czf $OUT/final.tgz -C /tmp final' EXIT
trap 'exit 143' TERM INT
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }

timeout 150 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -3 $R/gpu-equivalence.log
timeout 40 $B/test-gpu --ignored --nocapture gpu_two_workers > $R/gpu-devices-0-0.log 2>&1; echo "devices 0,0 rc=$?"; tail -2 $R/gpu-devices-0-0.log

for b in polyrsa $P polyrsa-6d79a57; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
{ for i in 1 2; do for b in polyrsa-6d79a57 $P polyrsa; do
    rm -rf /tmp/tc; $B/$b run --backend cuda --quiet --out /tmp/tc > /dev/null 2>&1
    echo "thesis case, $b: $(tt /tmp/tc)"; cp /tmp/tc/results.json $R/runs/tc-$b.json; done; done
  rm -rf /tmp/tct; $B/polyrsa run --backend cuda --pipeline thesis --quiet --out /tmp/tct > /dev/null 2>&1; echo "thesis case, polyrsa --pipeline thesis: $(tt /tmp/tct)"
  cmp /tmp/tc/packing.csv /tmp/tct/packing.csv && echo "thesis case: device == thesis pipeline"
  F="--backend cuda --world 100 --added 512 --threshold 0.1 --voxel-cap 8000000 --pipeline thesis --quiet"
  for b in $P polyrsa; do rm -rf /tmp/o; $B/$b run $F --out /tmp/o > /dev/null 2>&1; echo "world 100 K 512 T 0.1 cap 8e6, thesis pipeline, $b: $(tt /tmp/o)"; cp /tmp/o/results.json $R/runs/w100-k512-$b.json; done
} 2>&1 | tee $R/thesis-case.txt

for b in polyrsa-6d79a57 polyrsa; do [ $(rem) -gt 200 ] || break
  p=$([ $b != polyrsa-6d79a57 ] && echo "--pipeline thesis"); timeout 25 $B/$b bench sizes --backend cuda $p --trials 1 --out $R/sizes-$b > $R/sizes-$b.log 2>&1
  echo "bench sizes, thesis pipeline, $b: rc=$? $(tail -2 $R/sizes-$b.log | head -1)"; done 2>&1 | tee $R/sizes.txt
[ $(rem) -gt 120 ] && { s=$(date +%s); t=$(( $(rem) - 80 )); [ $t -gt 200 ] && t=200; timeout $t $B/polyrsa bench scale --backend cuda --trials 2 --thesis-seconds 20 --out $R/scale > $R/scale.log 2>&1
  echo "bench scale rc=$? $(( $(date +%s) - s )) s"; tail -n 30 $R/scale.log; } 2>&1 | tee $R/scale.txt
for b in polyrsa-6d79a57 polyrsa-thesis polyrsa-device; do [ $(rem) -gt 20 ] || break
  bin=${b%%-thesis}; bin=${bin%%-device}; p=""; [ $b != polyrsa-6d79a57 ] && p="--pipeline ${b##*-}"
  s=$(date +%s); timeout $(( $(rem) - 5 )) $B/$bin bench sweep --backend cuda $p --trials 2 --out $R/sweep-$b > $R/sweep-$b.log 2>&1
  echo "bench sweep $b: rc=$? $(( $(date +%s) - s )) s"; done 2>&1 | tee $R/sweep.txt
python3 - <<'PY' 2>&1 | tee -a $R/sweep.txt
import csv, statistics
def rows(name):
    out = {}
    for r in csv.DictReader(open(f'/tmp/final/sweep-{name}/runs.csv')):
        out.setdefault((r['world'], r['added'], r['threshold']), []).append(float(r['seconds']))
    return {k: statistics.mean(v) for k, v in out.items()}
old = rows('polyrsa-6d79a57')
for name in ['polyrsa-thesis', 'polyrsa-device']:
    try:
        new = rows(name); common = sorted(set(old) & set(new)); ratio = sorted(new[k] / old[k] for k in common)
        print('%s / 6d79a57, %d configurations: median %.3f, min %.3f, max %.3f, sum %.2f s against %.2f s, slower in %d' % (name, len(ratio), ratio[len(ratio)//2], ratio[0], ratio[-1], sum(new[k] for k in common), sum(old[k] for k in common), sum(r > 1 for r in ratio)))
    except Exception as e: print(name, 'comparison failed:', e)
PY
[ $(rem) -gt 40 ] && { s=$(date +%s); SCAN_DIR=$R/scan BACKEND=cuda SEED=20000 timeout $(( $(rem) - 5 )) bash results/dev-cpu-2core/scan-default-packings-2.sh $B/polyrsa
  echo "scan: $(( $(date +%s) - s )) s"; } 2>&1 | tee $R/scan-default-packings-gpu.txt
{ for w in 100 250 1000 3162; do for f in 1 2 4 8; do left $(( L - 15 )) || break
    k=$(( (w * w * f + 4095) / 4096 * 4096 )); for seed in 0 1; do rm -rf /tmp/k
    timeout 20 $B/polyrsa run --backend cuda --world $w --added $k --seed $seed --quiet --out /tmp/k > /dev/null 2>&1
    echo "K per cell $f: world $w K $k seed $seed rc=$? $(tt /tmp/k) $(grep -o '"iterations": [0-9]*' /tmp/k/results.json | tail -1) $(grep -o '"fig_num": [0-9]*' /tmp/k/results.json | tail -1)"; done; done; done; } 2>&1 | tee $R/added.txt
echo "total $(( $(date +%s) - START )) s"
