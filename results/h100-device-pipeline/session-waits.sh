#!/bin/bash
# One device call, everything on one card: the device pipeline that waits for the GPU twice per
# iteration (stage times from events, stage C's rounds launched ahead, counters gathered into one
# read) and keeps freed memory in the allocator's pool, against the binary before (polyrsa-prev,
# 2bc21d8) and before the device pipeline (polyrsa-6d79a57):
#   1. GPU equivalence (both pipelines x precisions, CPU == GPU bit for bit) and --devices 0,0;
#   2. the thesis case (75^2, K 4096, T 0.9), each binary three times, traced;
#   3. start-up and exit: wall clock against total_time, world 10 and 250, traced;
#   4. the thesis pipeline: bench sizes and bench sweep (trials 2), now against 6d79a57;
#   5. bench sweep on the device pipeline, default worlds to 3162^2, one 3162^2 checkpoint;
#   6. config5 seed 5063 at 20^2 (the near-stall of results/dev-cpu-2core/scan-default-packings-2.txt).
# Parts are skipped once the call nears its 10 minutes. Writes $OUT/waits.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/waits; mkdir -p $R/runs; START=$(date +%s)
left() { [ $(( $(date +%s) - START )) -lt $1 ]; }
trap 'rm -f $R/*/packing*; tar czf $OUT/waits.tgz -C /tmp waits' EXIT
trap 'exit 143' TERM INT
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
wall() { local s=$(date +%s%N); "$@" > /tmp/wall.log 2>&1; echo "$(( ($(date +%s%N) - s) / 1000000 )) ms rc=$?"; }

timeout 150 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -3 $R/gpu-equivalence.log
timeout 40 $B/test-gpu --ignored --nocapture gpu_two_workers > $R/gpu-devices-0-0.log 2>&1; echo "devices 0,0 rc=$?"; tail -2 $R/gpu-devices-0-0.log

# every binary once, so each has its PTX cached before anything is timed
for b in polyrsa polyrsa-prev polyrsa-6d79a57; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
{ for i in 1 2 3; do
    for b in polyrsa-6d79a57 polyrsa-prev polyrsa; do rm -rf /tmp/tc; $B/$b run --backend cuda --quiet --out /tmp/tc > /dev/null 2>&1; echo "thesis case, $b (its default pipeline): $(tt /tmp/tc)"; done
    for b in polyrsa-prev polyrsa; do for p in device thesis; do
      POLYRSA_TRACE=1 $B/$b run --backend cuda --pipeline $p --force --quiet --out /tmp/tc-$b-$p > /tmp/tc.log 2>&1
      echo "thesis case, $b --pipeline $p: $(tt /tmp/tc-$b-$p); $(grep -o 'trace [0-9.]* ms [a-z ]*' /tmp/tc.log | sed 's/trace //' | tr '\n' ';')"; done; done
  done
  cmp /tmp/tc-polyrsa-device/packing.csv /tmp/tc-polyrsa-prev-device/packing.csv && echo "thesis case: new == prev"
  cmp /tmp/tc-polyrsa-device/packing.csv /tmp/tc-polyrsa-thesis/packing.csv && echo "thesis case: device == thesis"
} 2>&1 | tee $R/thesis-case.txt
for d in /tmp/tc-polyrsa-device /tmp/tc-polyrsa-prev-device /tmp/tc-polyrsa-thesis; do cp $d/results.json $R/runs/$(basename $d).json; done

{ for i in 1 2 3; do for b in polyrsa-prev polyrsa; do for w in 10 250; do
    s=$(date +%s%N); POLYRSA_TRACE=1 $B/$b run --backend cuda --world $w --quiet --force --out /tmp/t > /tmp/t.log 2>&1
    echo "$b --world $w: wall $(( ($(date +%s%N) - s) / 1000000 )) ms, $(tt /tmp/t); $(grep -o 'trace [0-9.]* ms [a-z ]*' /tmp/t.log | sed 's/trace //' | tr '\n' ';')"
  done; done; done; } 2>&1 | tee $R/startup.txt

for i in 1 2; do for b in polyrsa-6d79a57 polyrsa; do left 200 || break
  p=$([ $b = polyrsa ] && echo "--pipeline thesis"); timeout 25 $B/$b bench sizes --backend cuda $p --trials 1 --out $R/sizes-$b-$i > $R/sizes-$b-$i.log 2>&1
  echo "bench sizes, thesis pipeline, $b: rc=$? $(tail -2 $R/sizes-$b-$i.log | head -1)"; done; done 2>&1 | tee $R/sizes.txt
for b in polyrsa-6d79a57 polyrsa-thesis polyrsa-device polyrsa-prev-thesis; do left 330 || break
  bin=${b%%-thesis}; bin=${bin%%-device}; p=""; [ $b != polyrsa-6d79a57 ] && p="--pipeline ${b##*-}"
  s=$(date +%s); timeout 100 $B/$bin bench sweep --backend cuda $p --trials 2 --out $R/sweep-$b > $R/sweep-$b.log 2>&1
  echo "bench sweep $b: rc=$? $(( $(date +%s) - s )) s"; done 2>&1 | tee $R/sweep.txt
python3 - <<'PY' 2>&1 | tee -a $R/sweep.txt
import csv, glob, statistics
def rows(name):
    out = {}
    for r in csv.DictReader(open(f'/tmp/waits/sweep-{name}/runs.csv')):
        out.setdefault(tuple(r[k] for k in list(r)[:3]), []).append(float([v for k, v in r.items() if 'time' in k or 'second' in k][0]))
    return {k: statistics.mean(v) for k, v in out.items()}
try:
    old, thesis, device = rows('polyrsa-6d79a57'), rows('polyrsa-thesis'), rows('polyrsa-device')
    try:
        prev = rows('polyrsa-prev-thesis'); common = sorted(set(old) & set(prev)); ratio = sorted(prev[k] / old[k] for k in common)
        print('thesis pipeline of 2bc21d8 / 6d79a57: median %.3f, min %.3f, max %.3f, sum %.2f s' % (ratio[len(ratio)//2], ratio[0], ratio[-1], sum(prev[k] for k in common)))
    except Exception as e: print('no 2bc21d8 sweep:', e)
    common = sorted(set(old) & set(thesis))
    ratio = sorted(thesis[k] / old[k] for k in common)
    print('thesis pipeline now / 6d79a57, %d configurations: median %.3f, min %.3f, max %.3f, sum %.2f s / %.2f s' % (len(ratio), ratio[len(ratio)//2], ratio[0], ratio[-1], sum(thesis[k] for k in common), sum(old[k] for k in common)))
    common = sorted(set(old) & set(device))
    ratio = sorted(device[k] / old[k] for k in common)
    print('device pipeline / 6d79a57, %d configurations: median %.3f, min %.3f, max %.3f, sum %.2f s' % (len(ratio), ratio[len(ratio)//2], ratio[0], ratio[-1], sum(device[k] for k in common)))
except Exception as e: print('sweep comparison failed:', e)
PY

for wt in 1000:20 3162:40; do w=${wt%:*}; left 400 || break
  for b in polyrsa-prev polyrsa; do timeout ${wt#*:} $B/$b run --backend cuda --world $w --quiet --force --out /tmp/w$w-$b > /dev/null 2>&1; echo "world $w $b rc=$? $(tt /tmp/w$w-$b)"; done
  cmp /tmp/w$w-polyrsa/packing.csv /tmp/w$w-polyrsa-prev/packing.csv && echo "world $w: new == prev"; cp /tmp/w$w-polyrsa/results.json $R/runs/w$w.json; done 2>&1 | tee $R/worlds.txt
left 430 && { POLYRSA_TRACE=1 timeout 40 $B/polyrsa run --backend cuda --world 3162 --checkpoint-seconds 1 --quiet --force --out /tmp/ck 2>&1 | grep -v theta; ls -la /tmp/ck; } 2>&1 | tee $R/checkpoint-trace.txt
left 460 && { timeout 60 $B/polyrsa run --backend cuda --shape config5 --world 20 --seed 5063 --quiet --force --out /tmp/c5 2>&1 | tail -2; cp /tmp/c5/results.json $R/runs/config5-5063.json; } 2>&1 | tee $R/config5-5063.txt
left 520 && { timeout 60 $B/polyrsa bench scale --backend cuda --out $R/scale > $R/scale.log 2>&1; echo "bench scale rc=$?"; tail -12 $R/scale.log; } 2>&1 | tee $R/scale.txt
echo "total $(( $(date +%s) - START )) s"
