#!/bin/bash
# A short device call: the start-up and exit of a run before (polyrsa-before: the CUDA context
# released at the end of `run`) and after leaving it to the process exit, traced phase by phase
# (POLYRSA_TRACE); and one checkpoint of a 3162^2 packing with the CRC-32 state checksum and with FNV (before).
# Writes $OUT/exit.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/exit; mkdir -p $R
trap 'tar czf $OUT/exit.tgz -C /tmp exit' EXIT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
$B/polyrsa run --backend cuda --world 10 --quiet --force --out /tmp/warm > /dev/null 2>&1
{ for i in 1 2 3; do for b in polyrsa-before polyrsa; do for w in 10 75; do
  s=$(date +%s%N); POLYRSA_TRACE=1 $B/$b run --backend cuda --world $w --quiet --force --out /tmp/t > /tmp/t.log 2>&1
  echo "$b --world $w: wall $(( ($(date +%s%N) - s) / 1000000 )) ms, $(grep -o '"total_time": [0-9.]*' /tmp/t/results.json | tail -1); $(grep -o 'trace [0-9.]* ms [a-z ]*' /tmp/t.log | sed 's/trace //' | tr '\n' ';')"
done; done; done; } 2>&1 | tee $R/exit.txt
for b in polyrsa polyrsa-before; do echo "$b:"; rm -rf /tmp/ck
  POLYRSA_TRACE=1 timeout 60 $B/$b run --backend cuda --world 3162 --checkpoint-seconds 1 --quiet --out /tmp/ck 2>&1 | grep -v theta; done 2>&1 | tee $R/checkpoint-trace.txt
