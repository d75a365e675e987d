#!/bin/bash
# every builtin shape but fibrinogen, free and wall, both precisions, 30 seeds each on 12x7 cells,
# each series checked by `polyrsa check --exact` (check's own geometry: overlaps, walls, probe,
# exact saturation)
B=/tmp/polyrsa-scan2
out=/tmp/scan2; rm -rf $out; mkdir -p $out
for shape in disk dimer_x01 dimer_x05 dimer_x09 config1 config2 config3 config4 config5 config6 config7; do
  for b in wall; do for pr in f64 f32; do
    d=$out/$shape-$b-$pr
    nice $B run --backend cpu --shape $shape --world 12x7 --boundary $b --precision $pr --collectors 30 --seed 100 --quiet --out $d > $d.run 2>&1
    nice $B check $d --exact > $d.check 2>&1; rc=$?
    echo "$shape $b $pr run: $(tail -1 $d.run | cut -c1-60) check rc=$rc: $(tail -1 $d.check)"
  done; done
done
