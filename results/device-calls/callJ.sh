#!/bin/bash
# call J (about 420 s): what call F leaves out (issue 23's table): 10^8 shapes (run --world 10000,
# npy, checked), bench scale at 10000^2 cells new/03ece70, start-up outside polyrsa, and the stall
# scan with batched series (streams, and lanes with POLYRSA_LANES=1)
bash results/device-call.sh callJ --limit 420 --timeout 150 \
  --bin new=.device-bin/suite/polyrsa --bin old=.device-bin/polyrsa-03ece70 \
  --use new --check 200 'run=--world 10000 --packing-format npy' \
  --use new,old --check 0 'bench=scale --pipeline device --worlds 10000 --trials 1' \
  probes \
  --bin lanes='POLYRSA_LANES=1 .device-bin/suite/polyrsa' --use new,lanes scan=6000
