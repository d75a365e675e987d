#!/bin/bash
# One device call for issue 8 (the device-resident pipeline), everything that belongs together
# on one card: equivalence (CPU == GPU device == GPU thesis, bit for bit), NVRTC cache start-up,
# the thesis case on both pipelines, default-flag worlds to 3162^2, the same 1000^2 packing on
# the 16-core CPU emulation, a check of the 1000^2 packing, bench sizes on both pipelines, and a
# scan of default packings for stalls. Parts are skipped once the call nears its 10 minutes.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/session; mkdir -p $R/runs; START=$(date +%s)
# the device tool brings back at most 8 files: everything goes into one archive at the end
left() { [ $(( $(date +%s) - START )) -lt $1 ]; }
# whatever happens (a timeout included), the archive of what was measured comes back
trap 'rm -f $R/bench-sizes-*/packing*; tar czf $OUT/session.tgz -C /tmp session' EXIT
trap 'exit 143' TERM INT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
t() { local s=$(date +%s%N); "$@"; local rc=$?; echo "wall $(( ($(date +%s%N) - s) / 1000000 )) ms rc=$rc: $*"; }
tt() { grep -o '"total_time": [0-9.e-]*\|"fig_num": [0-9]*\|"saturated": [a-z]*\|"iterations": [0-9]*\|"added_fig_num": [0-9]*\|"voxel_removal_treshold": [0-9.]*' $1/results.json | sort -u | tr '\n' ' '; echo; }
timeout 120 $B/test-gpu --ignored --nocapture gpu_pipelines_equal > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -3 $R/gpu-equivalence.log
timeout 40 $B/test-gpu --ignored --nocapture gpu_two_workers > $R/gpu-devices-0-0.log 2>&1; echo "devices 0,0 rc=$?"; tail -2 $R/gpu-devices-0-0.log
for i in 1 2; do t $B/polyrsa run --backend cuda --world 250 --quiet --out /tmp/w250-$i; tt /tmp/w250-$i; done 2>&1 | tee $R/startup.log
for p in thesis device thesis device; do t $B/polyrsa run --backend cuda --pipeline $p --force --quiet --out /tmp/tc-$p; tt /tmp/tc-$p; done 2>&1 | tee $R/thesis-case.log
cmp /tmp/tc-thesis/packing.csv /tmp/tc-device/packing.csv && echo "thesis case: same packing" | tee -a $R/thesis-case.log
for wt in 250:10 333:10 1000:20 500:15 3162:40 2000:25; do w=${wt%:*}; left 150 || break
  timeout ${wt#*:} $B/polyrsa run --backend cuda --world $w --quiet --out /tmp/w$w >/dev/null 2>&1; echo "world $w rc=$? $(tt /tmp/w$w)"; done 2>&1 | tee $R/worlds.log
# a thin shape at the defaults: K grows with the voxels (config::VOXELS_PER_ATTEMPT)
left 160 && { timeout 30 $B/polyrsa run --backend cuda --shape fibrinogen --world 60 --quiet --out /tmp/fib60 >/dev/null 2>&1; echo "fibrinogen 60 rc=$? $(tt /tmp/fib60)"; } 2>&1 | tee -a $R/worlds.log
if left 190; then cap=$(grep -o '"voxel_num_treshold": [0-9.]*' /tmp/w1000/results.json | grep -o '[0-9]*' | head -1)
  timeout 40 $B/polyrsa run --backend cpu --world 1000 --voxel-cap $cap --quiet --out /tmp/cpu1000 >/dev/null 2>&1; echo "cpu 1000 rc=$? $(tt /tmp/cpu1000)" | tee -a $R/worlds.log
  cmp /tmp/cpu1000/packing.csv /tmp/w1000/packing.csv && echo "1000^2: cpu == gpu" | tee -a $R/worlds.log; fi
left 205 && timeout 15 $B/polyrsa check /tmp/w1000 --probes 100000 2>&1 | tee $R/check-1000.log
for p in device thesis; do left 225 || break; timeout 12 $B/polyrsa bench sizes --backend cuda --pipeline $p --trials 1 --out $R/bench-sizes-$p > $R/bench-sizes-$p.log 2>&1; echo "sizes $p rc=$?"; tail -3 $R/bench-sizes-$p.log; done
scan() { timeout $4 $B/polyrsa run --backend cuda --shape $1 --world $2 --collectors $3 --max-seconds 20 --quiet --out /tmp/scan-$1 > /dev/null 2>&1; echo "$1 rc=$?"; }
for s in dimer_x05:100 disk:100 dimer_x09:100 fibrinogen:30; do left 250 || break; scan ${s%:*} ${s#*:} 200 8; done
python3 - <<'PY' | tee $R/scan.txt
import json, glob, statistics
for f in sorted(glob.glob('/tmp/scan-*/results.json')):
    runs = json.load(open(f))['runs']
    peaks = [max(i['data']['voxel_num'] for i in r['iterations']) for r in runs]
    med = statistics.median(peaks)
    bad = [(r['configuration']['seed'], p, r['summary'].get('saturated')) for r, p in zip(runs, peaks) if p > 2 * med or not r['summary'].get('saturated')]
    times = sorted(r['summary']['total_time'] for r in runs)
    print(f.split('/')[2], 'packings', len(runs), 'saturated', sum(1 for r in runs if r['summary'].get('saturated')), 'median peak', med, 'max peak', max(peaks), 'median s %.4f max s %.4f' % (times[len(times)//2], times[-1]), 'outliers (seed, peak, saturated)', bad[:10])
PY
# issue 10: a large disk pool on the GPU, and what analysing it costs (16 cores)
if left 300; then t timeout 60 $B/polyrsa run --backend cuda --shape disk --world 380 --collectors 100 --quiet --out /tmp/disk380 > $R/disk380-run.log 2>&1; tail -2 $R/disk380-run.log | tee -a $R/analyze.log
  t timeout 30 $B/polyrsa analyze /tmp/disk380 --out $R/analyze-disk380 2>&1 | tee -a $R/analyze.log; fi
if left 390; then t timeout 40 $B/polyrsa run --backend cuda --shape dimer_x05 --world 300 --collectors 50 --quiet --out /tmp/dimer300 > $R/dimer300-run.log 2>&1; tail -2 $R/dimer300-run.log | tee -a $R/analyze.log
  t timeout 20 $B/polyrsa analyze /tmp/dimer300 --out $R/analyze-dimer300 2>&1 | tee -a $R/analyze.log; fi
for d in /tmp/fib60 /tmp/w250-1 /tmp/w333 /tmp/w500 /tmp/w1000 /tmp/w2000 /tmp/w3162 /tmp/tc-device /tmp/tc-thesis /tmp/cpu1000; do cp $d/results.json $R/runs/$(basename $d).json 2>/dev/null; done
echo "total $(( $(date +%s) - START )) s"
