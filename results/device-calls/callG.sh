#!/bin/bash
# call G (about 150 s, for little device time left): lanes on the GPU (test and the 100^2 x 1000
# series as lanes against one at a time), bench scale 03ece70/new, default fibrinogen, the gpu binary
source .device-bin/common.sh
for b in $NEW $OLD22; do log "$b: $($b --version 2>&1 | head -1)"; s0=$(date +%s%N); timeout 40 $b run --backend cuda --world 10 --quiet --out $W/warm-$RANDOM > $OUT/runs/warm-$(basename $b).log 2>&1; log "warm rc=$? $(ms $s0) ms"; done
s0=$(date +%s%N); POLYRSA_REQUIRE_GPU=1 timeout 40 $D/suite/gpu packings_batched --nocapture --test-threads=1 > $OUT/lanes-test.log 2>&1
log "lanes test rc=$? $(ms $s0) ms"; grep -E "test |test result|panicked" $OUT/lanes-test.log | tee -a $OUT/call.log
for v in 1 lanes; do s0=$(date +%s%N); a=$v; env=""; [ $v = lanes ] && { a=auto; env="POLYRSA_LANES=1 POLYRSA_TRACE=1"; }
  env $env timeout 40 $NEW run --backend cuda --world 100 --collectors 1000 --packings-at-once $a --quiet --out $W/s-$v > $OUT/series-$v.log 2>&1
  log "series 100^2 x 1000 $v rc=$? wall $(ms $s0) ms: $(grep -v '^trace' $OUT/series-$v.log | tail -2 | tr '\n' ' ')"
  cp $W/s-$v/results.json $OUT/series-$v.json 2>/dev/null
  n=0; d=0; for f in $W/s-1/packing_*.csv; do n=$((n+1)); cmp -s $f $W/s-$v/$(basename $f) || d=$((d+1)); done; log "$v: $n files compared with 1, $d differ"
done
for b in old new; do bin=$NEW; [ $b = old ] && bin=$OLD22
  timeout 30 $bin bench scale --backend cuda --pipeline device --worlds 100,1000,3162 --trials 3 --out $OUT/scale-$b > $OUT/scale-$b.log 2>&1
  log "scale $b rc=$?"; tail -12 $OUT/scale-$b.log | tee -a $OUT/call.log; done
s0=$(date +%s%N); timeout 20 $NEW run --backend cuda --shape fibrinogen --quiet --out $W/fib > $OUT/runs/fibrinogen-new.log 2>&1; log "fibrinogen new rc=$? wall $(ms $s0) ms: $(tail -1 $OUT/runs/fibrinogen-new.log)"; cp $W/fib/results.json $OUT/runs/fibrinogen-new.json
LOGS=$OUT/suite BINARIES="gpu" timeout 60 bash tests/gpu-suite.sh run $D/suite 2>&1 | tee -a $OUT/call.log
find $OUT -name 'packing*' -delete; log done
