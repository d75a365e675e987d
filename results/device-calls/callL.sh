#!/bin/bash
# call L (about 400 s): the fixed tests and the reliability and engine binaries on the GPU, default
# fibrinogen new/fd6c564 (packing seconds), bench series (10^6 cells, lanes 0/1), bench scale 100,1000 new/03ece70
source .device-bin/common.sh
for b in $NEW $OLD22 $OLD27; do s0=$(date +%s%N); timeout 60 $b run --backend cuda --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; log "warm $b rc=$? $(ms $s0) ms"; done
for b in $NEW $OLD27; do timeout 60 $b run --backend cuda --shape fibrinogen --world 10 --quiet --out $W/warm-$RANDOM > /dev/null 2>&1; done
for b in engine reliability; do s0=$(date +%s%N)
  LOGS=$OUT/suite BINARIES="$b" timeout 90 bash tests/gpu-suite.sh run $D/suite 2>&1 | tee -a $OUT/call.log; log "suite $b $(ms $s0) ms"; done
s0=$(date +%s%N); POLYRSA_REQUIRE_GPU=1 POLYRSA_BIN=$NEW timeout 60 $D/suite/reliability a_stop_inside_a_batched --nocapture --test-threads=1 2>&1 | grep -E "stops inside|^test |test result" | tee -a $OUT/call.log
for b in new old; do bin=$NEW; [ $b = old ] && bin=$OLD27
  for t in 1 2 3; do s0=$(date +%s%N); timeout 40 $bin run --backend cuda --shape fibrinogen --quiet --out $W/fib-$b-$t > /dev/null 2>&1; rc=$?
    log "fibrinogen $b rc=$rc wall $(ms $s0) ms: $(python3 -c "import json;s=json.load(open('$W/fib-$b-$t/results.json'))['runs'][0]['summary'];print('total_time',s['total_time'],'figures',s['fig_num'],'iterations',s['iterations'],'saturated',s['saturated'])")"
  done; done
for l in 0 1; do s0=$(date +%s%N); POLYRSA_LANES=$l timeout 100 $NEW bench series --backend cuda --worlds 25,100,300 --cells-per-series 1000000 --at-once 1,auto --trials 1 --probes 200 --out $W/series-lanes$l > $OUT/series-lanes$l.log 2>&1
  log "bench series lanes=$l rc=$? $(ms $s0) ms"; tail -8 $OUT/series-lanes$l.log | tee -a $OUT/call.log; done
for b in old new; do bin=$NEW; [ $b = old ] && bin=$OLD22
  timeout 60 $bin bench scale --backend cuda --pipeline device --worlds 100,1000 --trials 3 --probes 200 --out $W/scale-$b > $OUT/scale-$b.log 2>&1
  log "scale $b rc=$?"; tail -7 $OUT/scale-$b.log | tee -a $OUT/call.log; done
tar czf $OUT/suite-logs.tgz -C $OUT suite 2>/dev/null; rm -rf $OUT/suite $OUT/runs; log done
