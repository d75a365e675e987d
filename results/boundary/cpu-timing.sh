#!/bin/bash
# periodic, CPU emulation, one thread, base (eca149f) and branch alternated
out=/tmp/cpu-timing; rm -rf $out; mkdir -p $out
for world in 75 150; do for seed in 1 2 3 4; do for b in base branch; do
  bin=.device-bin/polyrsa; [ $b = base ] && bin=.device-bin/base/polyrsa
  d=$out/$b-$world-$seed
  RAYON_NUM_THREADS=1 $bin run --backend cpu --world $world --seed $seed --voxel-cap 100000000 --quiet --packing-format npy --out $d > /dev/null 2>&1
  python3 -c "import json;r=json.load(open('$d/results.json'))['runs'][0]['summary'];print('$b', $world, $seed, r['total_time'], r['fig_num'])"
  cmp -s $d/packing.npy $out/base-$world-$seed/packing.npy || echo "DIFFERENT packing $b $world $seed"
done; done; done
