#!/bin/bash
# One device call: why the thesis pipeline's small sweep packings (25^2-75^2) run up to 2.5x
# slower than 6d79a57 with the same voxel counts. Per configuration and binary, results.json
# with its per-iteration timers and voxel counts; polyrsa-diag (polyrsa-diag.patch: a wait and
# a trace line after every part of every stage) for where stage E's time goes; ncu's kernel
# durations for both binaries. Writes $OUT/small.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/small; mkdir -p $R; START=$(date +%s)
trap 'tar czf $OUT/small.tgz -C /tmp small' EXIT
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
for b in polyrsa polyrsa-b4a853c polyrsa-6d79a57 polyrsa-diag; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
for c in "50 4096 0.5" "25 512 0.3" "50 512 0.7"; do set -- $c; n=w$1-k$2-t$3
  for seed in 0 1; do
    for b in polyrsa-6d79a57 polyrsa-b4a853c polyrsa; do
      if [ $b = polyrsa-6d79a57 ]; then f="--voxel-cap 1000000"; else f="--voxel-cap 8000000 --pipeline thesis"; fi
      rm -rf /tmp/o; $B/$b run --backend cuda --world $1 --added $2 --threshold $3 --seed $seed $f --quiet --out /tmp/o > /dev/null 2>&1
      echo "$n seed $seed $b: $(tt /tmp/o)"; cp /tmp/o/results.json $R/$n-s$seed-$b.json
    done
    rm -rf /tmp/o; POLYRSA_TRACE=1 $B/polyrsa-diag run --backend cuda --world $1 --added $2 --threshold $3 --seed $seed --voxel-cap 8000000 --pipeline thesis --quiet --out /tmp/o > /dev/null 2> $R/$n-s$seed-trace.log
    echo "$n seed $seed polyrsa-diag (traced): $(tt /tmp/o)"
  done
done 2>&1 | tee $R/runs.txt
N=$(command -v ncu || ls /usr/local/cuda/bin/ncu /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1); echo "ncu: $N" | tee $R/ncu.txt
if [ -n "$N" ]; then for b in polyrsa-6d79a57 polyrsa; do
  if [ $b = polyrsa-6d79a57 ]; then f="--voxel-cap 1000000"; else f="--voxel-cap 8000000 --pipeline thesis"; fi
  rm -rf /tmp/o; timeout 120 $N --clock-control none --metrics gpu__time_duration.sum --csv $B/$b run --backend cuda --world 50 --added 4096 --threshold 0.5 --seed 0 $f --quiet --out /tmp/o > $R/ncu-$b.csv 2> $R/ncu-$b.err
  echo "ncu $b rc=$? $(wc -l < $R/ncu-$b.csv) lines"; done 2>&1 | tee -a $R/ncu.txt
python3 - <<'PY' 2>&1 | tee -a $R/ncu.txt
import csv, collections
for b in ['polyrsa-6d79a57', 'polyrsa']:
    try:
        lines = [l for l in open(f'/tmp/small/ncu-{b}.csv') if l.startswith('"')]
        t = collections.defaultdict(list)
        for r in csv.DictReader(lines):
            if r.get('Metric Name') == 'gpu__time_duration.sum':
                v = float(r['Metric Value'].replace(',', '')); u = r['Metric Unit']
                t[r['Kernel Name'].split('(')[0]].append(v * {'nsecond': 1e-3, 'usecond': 1, 'msecond': 1e3}.get(u, 1))
        for k, v in sorted(t.items()): print(b, k, 'launches', len(v), 'sum %.1f us' % sum(v), 'max %.1f us' % max(v))
    except Exception as e: print(b, 'failed', e)
PY
fi
echo "total $(( $(date +%s) - START )) s"
