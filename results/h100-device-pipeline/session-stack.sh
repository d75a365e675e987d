#!/bin/bash
# One device call, on one card: the kernels built for the shape's size class of disks (stage E's
# per-thread arrays: a 192-480 byte stack frame for 2 disks, was 2.6 KB), stage E's union test
# without the sub-voxel subdivision, and packing.csv formatted in parallel, against the binary of
# $PREV (default polyrsa-prev: the session's start, 2bc21d8) and before the device pipeline (polyrsa-6d79a57):
#   1. GPU equivalence (both pipelines x precisions, CPU == GPU bit for bit) and --devices 0,0;
#   2. the thesis case (75^2, K 4096, T 0.9), three times each;
#   3. start-up and exit: wall clock against total_time, world 10 and 250, traced;
#   4. the thesis pipeline against 6d79a57: bench sizes twice, bench sweep (trials 2);
#   5. bench sweep on the device pipeline, default worlds 1000^2 and 3162^2, bench scale.
# Parts are skipped once the call nears its 10 minutes; SKIP_SCALE=1 leaves out bench scale.
# PREV names the binary to compare with (default polyrsa-prev). Writes $OUT/stack.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; P=${PREV:-polyrsa-prev}; R=/tmp/stack; mkdir -p $R/runs; START=$(date +%s)
left() { [ $(( $(date +%s) - START )) -lt $1 ]; }
trap 'rm -f $R/*/packing* $R/*/results.json; tar czf $OUT/stack.tgz -C /tmp stack' EXIT
trap 'exit 143' TERM INT
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
phases() { grep -o 'trace [0-9.]* ms [a-z ]*' $1 | sed 's/trace //' | tr '\n' ';'; }

timeout 150 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -3 $R/gpu-equivalence.log
timeout 40 $B/test-gpu --ignored --nocapture gpu_two_workers > $R/gpu-devices-0-0.log 2>&1; echo "devices 0,0 rc=$?"; tail -2 $R/gpu-devices-0-0.log

for b in polyrsa $P polyrsa-6d79a57; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
{ for i in 1 2 3; do for b in polyrsa-6d79a57 $P polyrsa; do
    rm -rf /tmp/tc; POLYRSA_TRACE=1 $B/$b run --backend cuda --quiet --out /tmp/tc > /tmp/tc.log 2>&1
    echo "thesis case, $b: $(tt /tmp/tc); $(phases /tmp/tc.log)"; cp /tmp/tc/results.json $R/runs/tc-$b.json; done; done
  rm -rf /tmp/tct; $B/polyrsa run --backend cuda --pipeline thesis --quiet --out /tmp/tct > /dev/null 2>&1; echo "thesis case, polyrsa --pipeline thesis: $(tt /tmp/tct)"
  cmp /tmp/tc/packing.csv /tmp/tct/packing.csv && echo "thesis case: device == thesis pipeline"
} 2>&1 | tee $R/thesis-case.txt

{ for i in 1 2 3; do for b in $P polyrsa; do for w in 10 250; do
    s=$(date +%s%N); POLYRSA_TRACE=1 $B/$b run --backend cuda --world $w --quiet --force --out /tmp/t > /tmp/t.log 2>&1
    echo "$b --world $w: wall $(( ($(date +%s%N) - s) / 1000000 )) ms, $(tt /tmp/t); $(phases /tmp/t.log)"
  done; done; done; } 2>&1 | tee $R/startup.txt

for i in 1 2; do for b in polyrsa-6d79a57 polyrsa; do left 150 || break
  p=$([ $b = polyrsa ] && echo "--pipeline thesis"); timeout 25 $B/$b bench sizes --backend cuda $p --trials 1 --out $R/sizes-$b-$i > $R/sizes-$b-$i.log 2>&1
  echo "bench sizes, thesis pipeline, $b: rc=$? $(tail -2 $R/sizes-$b-$i.log | head -1)"; done; done 2>&1 | tee $R/sizes.txt
for b in polyrsa-6d79a57 polyrsa-thesis polyrsa-device; do left 300 || break
  bin=${b%%-thesis}; bin=${bin%%-device}; p=""; [ $b != polyrsa-6d79a57 ] && p="--pipeline ${b##*-}"
  s=$(date +%s); timeout 100 $B/$bin bench sweep --backend cuda $p --trials 2 --out $R/sweep-$b > $R/sweep-$b.log 2>&1
  echo "bench sweep $b: rc=$? $(( $(date +%s) - s )) s"; done 2>&1 | tee $R/sweep.txt
python3 - <<'PY' 2>&1 | tee -a $R/sweep.txt
import csv, statistics
def rows(name):
    out = {}
    for r in csv.DictReader(open(f'/tmp/stack/sweep-{name}/runs.csv')):
        out.setdefault((r['world'], r['added'], r['threshold']), []).append(float(r['seconds']))
    return {k: statistics.mean(v) for k, v in out.items()}
old = rows('polyrsa-6d79a57')
for name in ['polyrsa-thesis', 'polyrsa-device']:
    try:
        new = rows(name); common = sorted(set(old) & set(new)); ratio = sorted(new[k] / old[k] for k in common)
        print('%s / 6d79a57, %d configurations: median %.3f, min %.3f, max %.3f, sum %.2f s against %.2f s' % (name, len(ratio), ratio[len(ratio)//2], ratio[0], ratio[-1], sum(new[k] for k in common), sum(old[k] for k in common)))
    except Exception as e: print(name, 'comparison failed:', e)
PY

for wt in 1000:20 3162:40; do w=${wt%:*}; left 380 || break
  for b in $P polyrsa; do s=$(date +%s%N); POLYRSA_TRACE=1 timeout ${wt#*:} $B/$b run --backend cuda --world $w --quiet --force --out /tmp/w$w-$b > /tmp/w.log 2>&1
    echo "world $w $b rc=$? wall $(( ($(date +%s%N) - s) / 1000000 )) ms $(tt /tmp/w$w-$b); $(phases /tmp/w.log)"; done
  cp /tmp/w$w-polyrsa/results.json $R/runs/w$w.json; done 2>&1 | tee $R/worlds.txt
[ -z "$SKIP_SCALE" ] && left 420 && { timeout 150 $B/polyrsa bench scale --backend cuda --out $R/scale > $R/scale.log 2>&1; echo "bench scale rc=$?"; tail -14 $R/scale.log; } 2>&1 | tee $R/scale.txt
echo "total $(( $(date +%s) - START )) s"
