export LD_LIBRARY_PATH=/usr/local/cuda/lib64; export POLYRSA_CACHE_DIR=/tmp/polyrsa-cache
D=.device-bin; NEW=$D/suite/polyrsa; OLD22=$D/polyrsa-03ece70; OLD27=$D/polyrsa-fd6c564; W=/tmp/w
mkdir -p $W $OUT/runs $OUT/suite
log() { echo "$(date +%T) $*" | tee -a $OUT/call.log; }
ms() { echo $((($(date +%s%N)-$1)/1000000)); }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee $OUT/card.txt
