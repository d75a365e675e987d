#!/bin/bash
# call K (about 420 s): the two reliability tests that failed on the GPU in call F (logs), default
# fibrinogen and dimer new/fd6c564 with results.json, bench scale 03ece70/new (200 probes), bench series lanes 0/1
source .device-bin/common.sh
for b in $NEW $OLD22 $OLD27; do s0=$(date +%s%N); timeout 60 $b run --backend cuda --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; log "warm $b rc=$? $(ms $s0) ms"; done
for b in $NEW $OLD27; do timeout 60 $b run --backend cuda --shape fibrinogen --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; done
s0=$(date +%s%N); POLYRSA_REQUIRE_GPU=1 POLYRSA_BIN=$NEW timeout 90 $D/suite/reliability a_stop_inside_a_batched collectors_resume --nocapture --test-threads=1 > $OUT/reliability-two.log 2>&1
log "two reliability tests rc=$? $(ms $s0) ms"; grep -E "^test |test result|panicked" $OUT/reliability-two.log | tee -a $OUT/call.log
for b in new old; do bin=$NEW; [ $b = old ] && bin=$OLD27
  for s in fibrinogen dimer_x05; do for t in 1 2; do
    s0=$(date +%s%N); timeout 40 $bin run --backend cuda --shape $s --quiet --out $W/$s-$b-$t > $OUT/runs/$s-$b-$t.log 2>&1; rc=$?
    log "$s $b rc=$rc wall $(ms $s0) ms: $(tail -1 $OUT/runs/$s-$b-$t.log) seconds $(grep -m1 '"seconds"' $W/$s-$b-$t/results.json)"
    cp $W/$s-$b-$t/results.json $OUT/runs/$s-$b-$t.json 2>/dev/null
  done; done
done
i=0; for b in old new old new; do i=$((i+1)); bin=$NEW; [ $b = old ] && bin=$OLD22
  timeout 75 $bin bench scale --backend cuda --pipeline device --worlds 100,1000,3162 --trials 3 --probes 200 --out $W/scale-$b-$RANDOM > $OUT/scale-$i-$b.log 2>&1
  log "scale $b rc=$?"; tail -9 $OUT/scale-$i-$b.log | tee -a $OUT/call.log; done
for l in 0 1; do POLYRSA_LANES=$l timeout 80 $NEW bench series --backend cuda --worlds 25,100,300,1000 --at-once 1,auto --trials 1 --out $W/series-lanes$l > $OUT/series-lanes$l.log 2>&1
  log "bench series lanes=$l rc=$?"; tail -12 $OUT/series-lanes$l.log | tee -a $OUT/call.log; done
log done
