#!/bin/bash
# call N (about 550 s; parts 1, 3, 2 run in that order): where the device pipeline's 1000^2
# slowdown against 03ece70 came from, and whether a launch bound wins it back. Part 1: bench scale (device pipeline, 100,1000 x3) of
# 03ece70, 4e5f3a5 (issue 22 landed, before issue 27's stage E), 70d9998 and caea4fc (just before
# and after the boundary merge, issue 25 item 7) and the suite's binary, one round each in turn.
# Part 2: one block per SM (the default since issue 27's stage E: 128 registers) against two
# (POLYRSA_NVRTC_DEFINES=RSA_MIN_BLOCKS=2: 64 registers, more spills), same binary: bench scale
# 100,1000 x3, default dimer and fibrinogen, 3162^2 x1, the packings compared byte for byte.
# Baselines: bash results/device-call.sh prepare-baseline COMMIT for each of the four.
source .device-bin/common.sh
for c in 03ece70 4e5f3a5 70d9998 caea4fc new; do bin=$D/polyrsa-$c; [ $c = new ] && bin=$NEW
  s0=$(date +%s%N); timeout 90 $bin run --backend cuda --world 10 --quiet --out $W/warm-$c > /dev/null 2>&1; log "warm $c rc=$? $(ms $s0) ms"
  timeout 60 $bin bench scale --backend cuda --pipeline device --worlds 100,1000 --trials 3 --probes 200 --out $W/scale-$c > $OUT/scale-$c.log 2>&1
  log "scale $c rc=$?"; tail -6 $OUT/scale-$c.log | tee -a $OUT/call.log
done
# Part 1b (issue 22 asks for 3162^2 x3 too; bench scale's in-process check of 10^7 shapes took
# about 25 s a trial before 68a54e6): run --world 3162, seeds 0-2, packing time from results.json
for c in 03ece70 4e5f3a5 new; do bin=$D/polyrsa-$c; [ $c = new ] && bin=$NEW
  for seed in 0 1 2; do rm -rf $W/big-$c; timeout 45 $bin run --backend cuda --world 3162 --seed $seed --quiet --out $W/big-$c > /dev/null 2>&1
    log "3162 $c seed $seed rc=$?: $(python3 -c "import json;s=json.load(open('$W/big-$c/results.json'))['runs'][0]['summary'];print('total_time',s['total_time'],'figures',s['fig_num'])")"; done
done
rm -rf $W/big-*
# Part 3 (issue 27): bench shapes, every builtin at 30,000 shapes, fd6c564 and the new binary, and
# the new binary with stage E's windows from 3 disks on again (RSA_VOXEL_WINDOW_DISKS=2u, the old
# bound; the default is now 8), logs kept
s0=$(date +%s%N); timeout 90 $OLD27 run --backend cuda --world 10 --quiet --out $W/warm-fd > /dev/null 2>&1; log "warm fd6c564 rc=$? $(ms $s0) ms"
for v in new old w2; do bin=$NEW; env=""; [ $v = old ] && bin=$OLD27; [ $v = w2 ] && env="POLYRSA_NVRTC_DEFINES=RSA_VOXEL_WINDOW_DISKS=2u"
  env $env timeout 110 $bin bench shapes --backend cuda --target 30000 --trials 3 --probes 2000 --out $W/shapes-$v > $OUT/shapes-$v.log 2>&1
  log "shapes $v rc=$?"; cp $W/shapes-$v/results_shapes.csv $OUT/shapes-$v.csv 2>/dev/null; done
tar czf $OUT/shapes.tgz -C $OUT $(cd $OUT && ls shapes-*) && rm -f $OUT/shapes-*
for v in default min2; do env=""; [ $v = min2 ] && env="POLYRSA_NVRTC_DEFINES=RSA_MIN_BLOCKS=2"
  for s in dimer_x05 fibrinogen; do s0=$(date +%s%N); env $env timeout 90 $NEW run --backend cuda --shape $s --world 10 --quiet --out $W/warm-$v-$s > /dev/null 2>&1; log "warm $v $s rc=$? $(ms $s0) ms"; done
done
for round in 1 2; do for v in default min2; do env=""; [ $v = min2 ] && env="POLYRSA_NVRTC_DEFINES=RSA_MIN_BLOCKS=2"
  env $env timeout 70 $NEW bench scale --backend cuda --pipeline device --worlds 100,1000 --trials 3 --probes 200 --out $W/scale-$v-$round > $OUT/scale-$v-$round.log 2>&1
  log "scale $v round $round rc=$?"; tail -6 $OUT/scale-$v-$round.log | tee -a $OUT/call.log
  for s in dimer_x05 fibrinogen; do env $env timeout 40 $NEW run --backend cuda --shape $s --quiet --out $W/$s-$v-$round > /dev/null 2>&1; rc=$?
    log "$s $v rc=$rc: $(python3 -c "import json;r=json.load(open('$W/$s-$v-$round/results.json'))['runs'][0];s=r['summary'];print('total_time',s['total_time'],'figures',s['fig_num'],'E',round(sum(x['timers']['reject_voxels'] for x in r['iterations']),4))")"
  done
done; done
for s in dimer_x05 fibrinogen; do cmp $W/$s-default-1/packing.csv $W/$s-min2-1/packing.csv && log "$s: default and min2 packings identical"; done
for v in default min2; do env=""; [ $v = min2 ] && env="POLYRSA_NVRTC_DEFINES=RSA_MIN_BLOCKS=2"
  env $env timeout 40 $NEW run --backend cuda --world 3162 --quiet --out $W/big-$v > /dev/null 2>&1
  log "3162 $v rc=$?: $(python3 -c "import json;r=json.load(open('$W/big-$v/results.json'))['runs'][0];s=r['summary'];print('total_time',s['total_time'],'E',round(sum(x['timers']['reject_voxels'] for x in r['iterations']),4))")"; done
cmp $W/big-default/packing.csv $W/big-min2/packing.csv && log "3162: identical"
tar czf $OUT/logs.tgz -C $OUT $(cd $OUT && ls *.log) 2>/dev/null; rm -f $OUT/scale-*.log; rm -rf $OUT/runs $OUT/suite; log done
