#!/bin/bash
# call H (about 120 s): where the thesis pipeline's time goes, new against 6d79a57 (issue 23, item 3):
# the thesis case five times each, interleaved, then one run of each under ncu (every kernel's duration)
source .device-bin/common.sh
OLD6=$D/polyrsa-6d79a57
# the thesis pipeline of each binary (6d79a57 had no other), and a run folder's packing times
declare -A RUN=([old]="$OLD6 run --backend cuda" [new]="$NEW run --backend cuda --pipeline thesis")
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tr '\n' ' '; }
NCU=$(command -v ncu || ls /usr/local/cuda/bin/ncu /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
log "ncu: ${NCU:-none}"
for b in $NEW $OLD6; do timeout 60 $b run --backend cuda --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; log "warm $b rc=$?"; done
for i in 1 2 3 4 5; do
  s0=$(date +%s%N); timeout 30 ${RUN[old]} --quiet --out $W/t-old-$i > $OUT/runs/t-old-$i.log 2>&1
  log "thesis case 6d79a57 #$i rc=$? wall $(ms $s0) ms $(tt $W/t-old-$i)"
  s0=$(date +%s%N); timeout 30 ${RUN[new]} --quiet --out $W/t-new-$i > $OUT/runs/t-new-$i.log 2>&1
  log "thesis case new thesis #$i rc=$? wall $(ms $s0) ms $(tt $W/t-new-$i)"
  # expected to differ in the last shape only: since b120f70/47f26b9 stage E also removes voxels a union of figures covers
  # (on after a split that placed nothing), so the thesis case ends an iteration sooner (17 against 18; CPU, 2026-12-18)
  cmp -s $W/t-old-$i/packing.csv $W/t-new-$i/packing.csv; log "same packing file: $([ $? = 0 ] && echo yes || echo no) ($(ls $W/t-new-$i | tr '\n' ' '))"
done
cp $W/t-old-1/results.json $OUT/runs/t-old-1.json; cp $W/t-new-1/results.json $OUT/runs/t-new-1.json   # per-iteration stage timers side by side
# host page faults and CPU time of each (pinned staging and the second host voxel array would show here),
# the new binary with one rayon thread (its parallel squash), and a world where no array reaches 2 MiB (no staging)
ru() { python3 -c 'import resource,subprocess,sys,time; t=time.time(); subprocess.run(sys.argv[1:],stdout=subprocess.DEVNULL,stderr=subprocess.DEVNULL); r=resource.getrusage(resource.RUSAGE_CHILDREN); print(f"wall {1e3*(time.time()-t):.0f} ms minflt {r.ru_minflt} majflt {r.ru_majflt} utime {r.ru_utime:.3f} stime {r.ru_stime:.3f}")' "$@"; }
for i in 1 2 3; do
  log "rusage 6d79a57: $(ru ${RUN[old]} --quiet --out $W/r-old-$i) $(tt $W/r-old-$i)"
  log "rusage new: $(ru ${RUN[new]} --quiet --out $W/r-new-$i) $(tt $W/r-new-$i)"
  RAYON_NUM_THREADS=1 timeout 30 ${RUN[new]} --quiet --out $W/r1-new-$i > /dev/null 2>&1; log "new, RAYON_NUM_THREADS=1: $(tt $W/r1-new-$i)"
  timeout 30 ${RUN[old]} --world 25 --quiet --out $W/w25-old-$i > /dev/null 2>&1; log "25^2 6d79a57: $(tt $W/w25-old-$i)"
  timeout 30 ${RUN[new]} --world 25 --quiet --out $W/w25-new-$i > /dev/null 2>&1; log "25^2 new: $(tt $W/w25-new-$i)"
done
# a series of 5 (the staging memory is kept from packing to packing since 57e0b90): the packings' times
for b in old new; do
  s0=$(date +%s%N); timeout 60 ${RUN[$b]} --collectors 5 --quiet --out $W/c5-$b > $OUT/runs/c5-$b.log 2>&1
  log "series of 5 $b rc=$? wall $(ms $s0) ms: $(tt $W/c5-$b)"; done
POLYRSA_TRACE=1 timeout 30 ${RUN[new]} --quiet --out $W/t-trace > $OUT/runs/t-new-trace.log 2>&1; log "traced new thesis rc=$?"
# every kernel's duration (nsys is not on these machines: KINDS.md); equal sums put the gap on the host
if [ -n "$NCU" ]; then
  for b in old new; do
    timeout 120 $NCU --clock-control none --metrics gpu__time_duration.sum --csv --print-units base ${RUN[$b]} --quiet --out $W/n-$b > $OUT/ncu-$b.csv 2> $OUT/ncu-$b.err; log "ncu $b rc=$? $(wc -l < $OUT/ncu-$b.csv) lines"
    python3 - $OUT/ncu-$b.csv <<'PY' | tee -a $OUT/call.log
import csv, sys, collections
rows = [r for r in csv.reader(open(sys.argv[1])) if len(r) > 10]
if not rows: sys.exit(print("no ncu rows"))
h = rows[0]; k = h.index("Kernel Name"); v = h.index("Metric Value")
t = collections.defaultdict(lambda: [0, 0.0])
for r in rows[1:]:
    try: t[r[k].split("(")[0]][1] += float(r[v].replace(",", "")); t[r[k].split("(")[0]][0] += 1
    except ValueError: pass
for n, (c, ns) in sorted(t.items(), key=lambda x: -x[1][1]): print(f"  {n}: {c} launches, {ns/1e6:.3f} ms")
print(f"  all kernels: {sum(c for c, _ in t.values())} launches, {sum(ns for _, ns in t.values())/1e6:.3f} ms")
PY
  done
fi
find $OUT -name 'packing*' -delete; log done
