#!/bin/bash
# Default packings of every builtin shape on the CPU emulation, looking for stalls (issue 8, item
# 6): a packing is an outlier if it is not saturated or its peak voxel count passes twice the
# median. Fast shapes 1000 seeds at 20^2 cells, slow ones fewer at smaller worlds; --max-seconds
# 30 stops a stalled packing (it then shows as unsaturated). Writes scan-default-packings-2.txt.
# $SCAN_DIR and $SHAPES (shape:world:packings ...) override where it works and what it scans,
# $BACKEND (default cpu) where the packings run, $SEED (default 5000) the first seed.
B=${1:-target/release/polyrsa}; R=${SCAN_DIR:-/tmp/scan2}; rm -rf $R; mkdir -p $R
for s in ${SHAPES:-disk:20:1000 dimer_x01:20:1000 dimer_x05:20:1000 dimer_x09:20:1000 config1:20:1000 config2:20:1000 \
         config4:20:1000 config5:20:1000 config3:15:200 config6:15:200 config7:15:200 fibrinogen:10:200}; do
  IFS=: read shape world n <<< "$s"
  $B run --backend ${BACKEND:-cpu} --shape $shape --world $world --collectors $n --seed ${SEED:-5000} --max-seconds 30 --quiet --out $R/$shape > /dev/null 2>&1
done
python3 - "$R" <<'PY'
import json, glob, statistics, sys
for f in sorted(glob.glob(sys.argv[1] + '/*/results.json')):
    d = json.load(open(f)); runs = d['runs']
    peaks = [max(i['data']['voxel_num'] for i in r['iterations']) for r in runs]
    med = statistics.median(peaks)
    bad = [(r['configuration']['seed'], p, r['summary'].get('saturated')) for r, p in zip(runs, peaks) if p > 2 * med or not r['summary'].get('saturated')]
    times = sorted(r['summary']['total_time'] for r in runs)
    c = runs[0]['configuration']
    print(f.split('/')[-2], 'world', c['cell_num_world_size'][0], 'packings', len(runs), 'saturated', sum(1 for r in runs if r['summary'].get('saturated')),
          'median peak', med, 'max peak', max(peaks), 'median s %.4f max s %.4f' % (times[len(times)//2], times[-1]), 'outliers (seed, peak, saturated)', bad[:10])
PY
