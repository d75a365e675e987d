#!/bin/bash
# Second device session: re-verify GPU == CPU after the stage-E filter, bench sizes to 1000^2.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
B=.device-bin; R=/tmp/results2; mkdir -p $R
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
$B/test-gpu gpu_packings_equal_cpu_packings_row_for_row --nocapture > $R/gpu-equivalence.log 2>&1; echo "equivalence rc=$?"; tail -4 $R/gpu-equivalence.log
$B/polyrsa run --backend cuda --out $R/thesis-case --quiet 2>&1 | tail -2
timeout 60 $B/polyrsa bench sizes --backend cuda --trials 1 --out $R/bench-sizes-cuda > $R/bench-sizes-cuda.log 2>&1; echo "sizes rc=$?"; tail -3 $R/bench-sizes-cuda.log
timeout 110 $B/polyrsa bench sizes --backend cuda --trials 1 --max-world 1000 --step 250 --out $R/bench-sizes-large-cuda > $R/bench-sizes-large-cuda.log 2>&1; echo "large rc=$?"; tail -6 $R/bench-sizes-large-cuda.log
for b in cuda cpu; do timeout 45 $B/polyrsa run --backend $b --shape fibrinogen --world 30 --out $R/fibrinogen30-$b --quiet 2>&1 | grep seed; done; cmp $R/fibrinogen30-cuda/packing.csv $R/fibrinogen30-cpu/packing.csv && echo "fibrinogen 30: gpu == cpu"
rm -f $R/*/packing*.csv
tar czf $OUT/results2.tgz -C /tmp results2
