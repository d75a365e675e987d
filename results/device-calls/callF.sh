#!/bin/bash
# call F (590 s at most, most important first; what ran comes back): lanes on the GPU, the 100^2 x 1000
# series (issue 23), bench scale 03ece70/new (22), default fibrinogen new/fd6c564 (27), the thesis case,
# the suite one binary at a time, bench shapes new/old, bench series lanes 0/1
source .device-bin/common.sh
for b in $NEW $OLD22; do log "$b: $($b --version 2>&1 | head -1)"; s0=$(date +%s%N); timeout 60 $b run --backend cuda --world 10 --quiet --out $W/warm-$RANDOM > $OUT/runs/warm-$(basename $b).log 2>&1; log "warm rc=$? $(ms $s0) ms"; done
for b in $NEW $OLD27; do timeout 60 $b run --backend cuda --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; timeout 60 $b run --backend cuda --shape fibrinogen --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; log "warm $b fibrinogen rc=$?"; done
s0=$(date +%s%N); POLYRSA_REQUIRE_GPU=1 timeout 60 $D/suite/gpu packings_batched --nocapture --test-threads=1 > $OUT/lanes-test.log 2>&1
log "lanes test rc=$? $(ms $s0) ms"; grep -E "test |test result|panicked" $OUT/lanes-test.log | tee -a $OUT/call.log
s0=$(date +%s%N); POLYRSA_REQUIRE_GPU=1 POLYRSA_BIN=$NEW timeout 60 $D/suite/reliability a_stop_inside --nocapture --test-threads=1 > $OUT/stop-inside-test.log 2>&1
log "stop-inside tests rc=$? $(ms $s0) ms"; grep -E "^test |test result|panicked" $OUT/stop-inside-test.log | tee -a $OUT/call.log
for v in 1 auto lanes; do s0=$(date +%s%N); a=$v; env=""; [ $v = lanes ] && { a=auto; env="POLYRSA_LANES=1 POLYRSA_TRACE=1"; }
  env $env timeout 60 $NEW run --backend cuda --world 100 --collectors 1000 --packings-at-once $a --quiet --out $W/s-$v > $OUT/series-$v.log 2>&1
  log "series 100^2 x 1000 $v rc=$? wall $(ms $s0) ms: $(grep -v '^iteration' $OUT/series-$v.log | tail -2 | tr '\n' ' ')"
  cp $W/s-$v/results.json $OUT/series-$v.json 2>/dev/null
  n=0; d=0; for f in $W/s-1/packing_*.csv; do n=$((n+1)); cmp -s $f $W/s-$v/$(basename $f) || d=$((d+1)); done; log "$v: $n files compared with 1, $d differ"
done
s0=$(date +%s%N); timeout 40 $NEW check $W/s-lanes --no-exact > $OUT/check-lanes.log 2>&1; log "check lanes series rc=$? $(ms $s0) ms: $(tail -1 $OUT/check-lanes.log)"
for b in old new; do bin=$NEW; [ $b = old ] && bin=$OLD22
  timeout 60 $bin bench scale --backend cuda --pipeline device --worlds 100,1000,3162 --trials 3 --out $OUT/scale-$b > $OUT/scale-$b.log 2>&1
  log "scale $b rc=$?"; tail -12 $OUT/scale-$b.log | tee -a $OUT/call.log; done
for b in new old; do bin=$NEW; [ $b = old ] && bin=$OLD27
  for s in fibrinogen dimer; do
    s0=$(date +%s%N); timeout 40 $bin run --backend cuda --shape $s --quiet --out $W/$s-$b > $OUT/runs/$s-$b.log 2>&1; rc=$?
    log "$s $b rc=$rc wall $(ms $s0) ms: $(tail -1 $OUT/runs/$s-$b.log)"
    cp $W/$s-$b/results.json $OUT/runs/$s-$b.json 2>/dev/null
  done
  timeout 40 $NEW check $W/fibrinogen-$b > $OUT/runs/check-fib-$b.log 2>&1; log "check fibrinogen $b rc=$?: $(tail -1 $OUT/runs/check-fib-$b.log)"
done
POLYRSA_TRACE=1 timeout 20 $NEW run --backend cuda --quiet --out $W/thesis-case > $OUT/runs/thesis-case.log 2>&1; log "thesis case rc=$?"; cp $W/thesis-case/results.json $OUT/runs/thesis-case.json
for b in behaviour gpu engine precision boundary reliability; do s0=$(date +%s%N)
  LOGS=$OUT/suite BINARIES="$b" timeout 90 bash tests/gpu-suite.sh run $D/suite 2>&1 | tee -a $OUT/call.log; log "suite $b $(ms $s0) ms"; done
for b in new old; do bin=$NEW; [ $b = old ] && bin=$OLD27
  timeout 110 $bin bench shapes --backend cuda --target 30000 --trials 3 --out $OUT/shapes-$b > $OUT/shapes-$b.log 2>&1
  log "shapes $b rc=$?"; tail -16 $OUT/shapes-$b.log | tee -a $OUT/call.log; done
for l in 0 1; do POLYRSA_LANES=$l timeout 60 $NEW bench series --backend cuda --worlds 25,100,300,1000 --at-once 1,auto --trials 1 --out $OUT/series-lanes$l > $OUT/series-lanes$l.log 2>&1
  log "bench series lanes=$l rc=$?"; tail -12 $OUT/series-lanes$l.log | tee -a $OUT/call.log; done
find $OUT -name 'packing*' -delete; log done
