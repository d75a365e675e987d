#!/bin/bash
# A short device call: (1) the thesis pipeline against the binary of 6d79a57 (before the device
# pipeline), same card, after the fix that reuses host memory for its per-iteration copies;
# (2) where a cached run's start-up goes (probes/module_load.c: context, PTX load, CUBIN load).
# Writes $OUT/startup.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; O=$B/polyrsa-6d79a57; R=/tmp/startup; mkdir -p $R
trap 'rm -f $R/*/packing*; tar czf $OUT/startup.tgz -C /tmp startup' EXIT
nvidia-smi --query-gpu=name,driver_version,persistence_mode --format=csv,noheader | tee $R/device.txt
$B/polyrsa run --backend cuda --world 10 --quiet --force --out /tmp/warm > /dev/null 2>&1
for i in 1 2; do
  timeout 20 $O bench sizes --backend cuda --trials 1 --out $R/sizes-6d79a57-$i > $R/sizes-6d79a57-$i.log 2>&1; echo "sizes 6d79a57: $(tail -2 $R/sizes-6d79a57-$i.log | head -1)"
  timeout 20 $B/polyrsa bench sizes --backend cuda --pipeline thesis --trials 1 --out $R/sizes-thesis-$i > $R/sizes-thesis-$i.log 2>&1; echo "sizes thesis now: $(tail -2 $R/sizes-thesis-$i.log | head -1)"
  rm -rf /tmp/tc-old; $O run --backend cuda --quiet --out /tmp/tc-old > /dev/null 2>&1; echo "thesis case 6d79a57: $(grep -o '"total_time": [0-9.]*' /tmp/tc-old/results.json | tail -1)"
  for p in thesis device; do $B/polyrsa run --backend cuda --pipeline $p --force --quiet --out /tmp/tc-$p > /dev/null 2>&1; echo "thesis case $p now: $(grep -o '"total_time": [0-9.]*' /tmp/tc-$p/results.json | tail -1)"; done
done 2>&1 | tee $R/thesis-regression.txt
echo "HOME=$HOME CUDA_CACHE_DISABLE=${CUDA_CACHE_DISABLE:-unset} CUDA_CACHE_PATH=${CUDA_CACHE_PATH:-unset}; $(du -sh $HOME/.nv/ComputeCache 2>&1)" | tee $R/startup.txt
entry=$(ls $POLYRSA_CACHE_DIR/kernels-*.ptx | head -1)
python3 -c "
import sys; d=open(sys.argv[1],'rb').read(); i=d.index(b'ptx-fnv1a64 '); j=d.index(b'\n', i)
open('/tmp/k.ptx','wb').write(d[j+1:])" $entry
/usr/local/cuda/bin/ptxas -arch=sm_90 -o /tmp/k.cubin /tmp/k.ptx 2>&1 | tail -2
/usr/local/cuda/bin/nvcc -o /tmp/module_load results/h100-device-pipeline/probes/module_load.c -lcuda 2>&1 | tail -2
{ for i in 1 2 3; do /tmp/module_load /tmp/k.ptx /tmp/k.cubin; done
  echo "with CUDA_CACHE_DISABLE=1:"; for i in 1 2; do CUDA_CACHE_DISABLE=1 /tmp/module_load /tmp/k.ptx /tmp/k.cubin; done
  for b in cpu cuda cuda cuda; do s=$(date +%s%N); $B/polyrsa run --backend $b --world 10 --quiet --force --out /tmp/tiny > /dev/null 2>&1
    echo "polyrsa --backend $b --world 10: wall $(( ($(date +%s%N) - s) / 1000000 )) ms, $(grep -o '"total_time": [0-9.]*' /tmp/tiny/results.json | tail -1)"; done
  s=$(date +%s%N); $B/polyrsa --help > /dev/null; echo "polyrsa --help: $(( ($(date +%s%N) - s) / 1000000 )) ms"
  for m in default EAGER; do for w in 10 75; do echo "POLYRSA_TRACE, world $w, CUDA_MODULE_LOADING=$m:"
    env $([ $m = EAGER ] && echo CUDA_MODULE_LOADING=EAGER) POLYRSA_TRACE=1 $B/polyrsa run --backend cuda --world $w --quiet --force --out /tmp/trace 2>&1 | grep -v theta; done; done
} 2>&1 | tee -a $R/startup.txt
# issue 12: what one checkpoint of a 3162^2 packing costs (state file of figures and voxels)
POLYRSA_TRACE=1 timeout 60 $B/polyrsa run --backend cuda --world 3162 --checkpoint-seconds 1 --quiet --out /tmp/ck 2>&1 | grep -v theta | tee $R/checkpoint-trace.txt
ls -la /tmp/ck | tee -a $R/checkpoint-trace.txt
