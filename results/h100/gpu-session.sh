#!/bin/bash
# One device session: equivalence test, the thesis case, both benches on the GPU, sizes on the CPU.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
B=.device-bin; R=/tmp/results; mkdir -p $R
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $R/device.txt; nproc >> $R/device.txt; cat $R/device.txt
$B/test-gpu gpu_packings_equal_cpu_packings_row_for_row --nocapture > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -16 $R/gpu-equivalence.log
$B/polyrsa run --backend cuda --out $R/thesis-case --quiet 2>&1 | tail -2; $B/polyrsa check $R/thesis-case
$B/polyrsa run --backend cuda --world 100 --out /tmp/w100 --quiet 2>&1 | tail -1; $B/polyrsa run --backend cpu --world 100 --out /tmp/w100c --quiet 2>&1 | tail -1; cmp /tmp/w100/packing.csv /tmp/w100c/packing.csv && echo "world100 packing.csv: gpu == cpu"
timeout 90 $B/polyrsa bench sizes --backend cuda --trials 3 --out $R/bench-sizes-cuda > $R/bench-sizes-cuda.log 2>&1; echo "sizes cuda rc=$?"; tail -32 $R/bench-sizes-cuda.log
timeout 70 $B/polyrsa bench sizes --backend cpu --trials 3 --out $R/bench-sizes-cpu > $R/bench-sizes-cpu.log 2>&1; echo "sizes cpu rc=$?"; tail -32 $R/bench-sizes-cpu.log
timeout 120 $B/polyrsa bench sweep --backend cuda --trials 2 --out $R/bench-sweep-cuda > $R/bench-sweep-cuda.log 2>&1; echo "sweep rc=$?"; tail -5 $R/bench-sweep-cuda.log
timeout 60 $B/polyrsa bench sizes --backend cuda --trials 1 --max-world 1000 --step 250 --out $R/bench-sizes-large-cuda > $R/bench-sizes-large-cuda.log 2>&1; echo "large sizes rc=$?"; tail -6 $R/bench-sizes-large-cuda.log
tar czf $OUT/results.tgz -C /tmp results
