#!/bin/bash
# Diagnosis call: where the thesis pipeline's stage E time goes on the GPU (the bench sweep's
# slowest configuration, world 100, K 512, T 0.1), against 6d79a57; the host's pageable and
# pinned copy speed (PyTorch); and the wall clock with and without the driver's teardown at exit.
# polyrsa-diag is HEAD plus trace points, POLYRSA_PINNED (page-locked staging) and
# POLYRSA_FAST_EXIT (_exit after the files are written): an experiment build, not committed.
# Writes $OUT/diag.tgz.
export LD_LIBRARY_PATH=/usr/local/cuda/lib64:$LD_LIBRARY_PATH
export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
B=.device-bin; R=/tmp/diag; mkdir -p $R
trap 'tar czf $OUT/diag.tgz -C /tmp diag' EXIT
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $R/device.txt
tt() { grep -o '"total_time": [0-9.e-]*' $1/results.json | tail -1; }
python3 - <<'PY' 2>&1 | tee $R/copies.txt
import torch, time
n = 144 << 20
d = torch.empty(n, dtype=torch.uint8, device='cuda')
for pinned in (False, True):
    h = torch.empty(n, dtype=torch.uint8, pin_memory=pinned)
    for name, f in (('d2h', lambda: h.copy_(d)), ('h2d', lambda: d.copy_(h))):
        f(); torch.cuda.synchronize()
        t = time.perf_counter()
        for _ in range(5): f()
        torch.cuda.synchronize()
        print(f"{'pinned' if pinned else 'pageable'} {name} 144 MiB: {5 * n / (time.perf_counter() - t) / 1e9:.1f} GB/s")
PY
for b in polyrsa polyrsa-diag; do $B/$b run --backend cuda --world 10 --quiet --out /tmp/warm-$b > /dev/null 2>&1; done
F="--backend cuda --world 100 --added 512 --threshold 0.1 --voxel-cap 8000000 --quiet"
{ for i in 1 2; do
    rm -rf /tmp/o; $B/polyrsa-6d79a57 run $F --out /tmp/o > /dev/null 2>&1; echo "6d79a57: $(tt /tmp/o)"
    rm -rf /tmp/o; $B/polyrsa run $F --pipeline thesis --out /tmp/o > /dev/null 2>&1; echo "polyrsa thesis: $(tt /tmp/o)"
    rm -rf /tmp/o; POLYRSA_PINNED=1 $B/polyrsa-diag run $F --pipeline thesis --out /tmp/o > /dev/null 2>&1; echo "diag pinned thesis: $(tt /tmp/o)"
  done
  rm -rf /tmp/o; POLYRSA_TRACE=1 $B/polyrsa-diag run $F --pipeline thesis --out /tmp/o > $R/trace-pageable.log 2>&1; echo "diag traced pageable: $(tt /tmp/o)"
  rm -rf /tmp/o; POLYRSA_TRACE=1 POLYRSA_PINNED=1 $B/polyrsa-diag run $F --pipeline thesis --out /tmp/o > $R/trace-pinned.log 2>&1; echo "diag traced pinned: $(tt /tmp/o)"
  cp /tmp/o/results.json $R/pinned-results.json
  for i in 1 2 3; do for e in "" 1; do for w in 10 250; do rm -rf /tmp/w
    if [ -n "$e" ]; then export POLYRSA_FAST_EXIT=1; else unset POLYRSA_FAST_EXIT; fi
    s=$(date +%s%N); POLYRSA_TRACE=1 $B/polyrsa-diag run --backend cuda --world $w --quiet --out /tmp/w > /tmp/w.log 2>&1; x=$(date +%s%N)
    echo "world $w fast_exit=${e:-no}: wall $(( (x - s) / 1000000 )) ms, $(tt /tmp/w); $(grep -o 'trace [0-9.]* ms [a-z ]*' /tmp/w.log | sed 's/trace //' | tr '\n' ';')"
  done; done; done
} 2>&1 | tee $R/diag.txt
