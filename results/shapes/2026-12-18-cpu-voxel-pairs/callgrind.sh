# callgrind counts, head vs fast, same packings?
run() { # name binary args
  rm -rf /tmp/cgc-$1; RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=/tmp/cgc-$1.out $2 run --backend cpu $3 --quiet --out /tmp/cgc-$1 > /tmp/cgc-$1.log 2>&1
  grep refs /tmp/cgc-$1.log | awk '{print $NF}' | tr -d ,
}
for case in "thesis|--pipeline thesis" "dimer|" "config3|--shape config3 --world 40" "config6|--shape config6 --world 40" "dimer_x05|--shape dimer_x05 --world 60" "disk|--shape disk --world 100" "fibrinogen|--shape fibrinogen --world 6" "thesis32|--precision f32"; do
  name=${case%%|*}; args=${case#*|}
  a=$(run $name-head /tmp/polyrsa-head "$args"); b=$(run $name-fast /tmp/polyrsa-fast "$args")
  same=$(cmp -s /tmp/cgc-$name-head/packing.csv /tmp/cgc-$name-fast/packing.csv && echo same || echo DIFFERENT)
  echo "$name head $a fast $b ratio $(echo "scale=4; $b / $a" | bc) $same"
done
