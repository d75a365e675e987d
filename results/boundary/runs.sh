#!/bin/bash
# disks (cell = disk diameter = 1), free, wall and periodic, L = 50, 100, 200, 400 cells,
# accuracy mode until SE <= 5e-5 (at most 20000 packings, 900 s per series)
B=/tmp/polyrsa-phys
OUT=/tmp/phys2
mkdir -p $OUT
for L in 50 100 200 400; do
  for b in free wall periodic; do
    start=$(date +%s)
    nice -n 10 $B run --backend cpu --shape disk --world $L --boundary $b --until-se 5e-5 --collectors 20000 --max-seconds 900 --quiet --out $OUT/disk-$b-$L > $OUT/disk-$b-$L.stdout 2> $OUT/disk-$b-$L.stderr
    echo "$L $b rc=$? $(( $(date +%s) - start )) s" >> $OUT/log.txt
  done
done
echo finished >> $OUT/log.txt
#!/bin/bash
# the series the full disk stopped, again: npy packing files (32 bytes a shape), removed once the
# series' results.json is written (only results.json's theta is needed here)
B=/tmp/polyrsa-phys
OUT=/tmp/phys2
for job in "wall 200" "periodic 200" "free 400" "wall 400"; do
  set -- $job; b=$1; L=$2
  start=$(date +%s)
  nice -n 10 $B run --backend cpu --shape disk --world $L --boundary $b --until-se 5e-5 --collectors 20000 --max-seconds 900 --packing-format npy --quiet --out $OUT/disk-$b-$L > $OUT/disk-$b-$L.stdout 2> $OUT/disk-$b-$L.stderr
  echo "$L $b rc=$? $(( $(date +%s) - start )) s" >> $OUT/log.txt
  rm -f $OUT/disk-$b-$L/packing_*.npy
done
echo finished >> $OUT/log.txt
