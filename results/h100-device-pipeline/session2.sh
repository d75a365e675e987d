#!/bin/bash
# Device session 2 (issue 8): bench scale (both pipelines, default flags), bench sizes with
# both pipelines, and a scan of default packings of every builtin shape for stalls and floods.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=$OUT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
timeout 280 $B/polyrsa bench scale --backend cuda --trials 1 --probes 20000 --thesis-seconds 20 --worlds 100,250,333,500,1000,2000,3162 --out $R/bench-scale > $R/bench-scale.log 2>&1; echo "scale rc=$?"; cat $R/bench-scale.log | tail -16
for p in device thesis; do timeout 60 $B/polyrsa bench sizes --backend cuda --pipeline $p --trials 3 --out $R/bench-sizes-$p > $R/bench-sizes-$p.log 2>&1; echo "sizes $p rc=$?"; done
python3 - <<'PY'
import csv, os
for p in ['device', 'thesis']:
    f = os.environ['OUT'] + f'/bench-sizes-{p}/results_sizes_avg.csv'
    if os.path.exists(f): print(p, [row for row in csv.reader(open(f))][-3:])
PY
# default packings of every builtin shape: saturated? peak voxels per packing
scan() { timeout $4 $B/polyrsa run --backend cuda --shape $1 --world $2 --collectors $3 --max-seconds 20 --quiet --out /tmp/scan-$1 > /dev/null 2> /tmp/scan-$1.err; echo "$1 rc=$?"; }
for s in dimer_x05 dimer_x09 dimer_x01 disk config1 config2 config3 config4 config5 config6 config7; do scan $s 100 400 25; done
scan fibrinogen 30 200 25
python3 - <<'PY' | tee $OUT/scan.txt
import json, glob, statistics
for f in sorted(glob.glob('/tmp/scan-*/results.json')):
    runs = json.load(open(f))['runs']
    peaks = [max(i['data']['voxel_num'] for i in r['iterations']) for r in runs]
    med = statistics.median(peaks)
    bad = [(r['configuration']['seed'], p, r['summary'].get('saturated')) for r, p in zip(runs, peaks) if p > 2 * med or not r['summary'].get('saturated')]
    times = sorted(r['summary']['total_time'] for r in runs)
    print(f.split('/')[2], 'packings', len(runs), 'saturated', sum(1 for r in runs if r['summary'].get('saturated')), 'median peak', med, 'max peak', max(peaks), 'median s %.4f max s %.4f' % (times[len(times)//2], times[-1]), 'outliers (seed, peak, saturated)', bad[:10])
PY
