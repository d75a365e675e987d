#!/bin/bash
# Runs submit.sh, polyrsa-array.sbatch and merge.sbatch against a real Slurm: a single-node
# cluster (munged, slurmctld, slurmd) started here, on this machine's CPUs, then checks that the
# merged folder holds exactly the packings one run of the whole series writes. Needs root and
# the distribution's packages (Debian: apt-get install slurm-wlm munge). The log of a run is
# committed as examples/slurm/local-slurm-test.log.
#
#   examples/slurm/local-slurm-test.sh [path to polyrsa, default target/release/polyrsa]
set -eu
here=$(cd "$(dirname "$0")" && pwd)
polyrsa=$(realpath "${1:-target/release/polyrsa}")
work=/tmp/polyrsa-slurm-test
for daemon in slurmd slurmctld munged; do pkill -x "$daemon" 2>/dev/null || true; done
sleep 1
rm -rf "$work"
mkdir -p "$work"/{state,spool,log,munge,run} /etc/slurm /run/munge
node=$(hostname -s)
cpus=$(nproc)

# munge: a fresh key, the daemon in the foreground's place
dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
chown munge:munge /etc/munge/munge.key 2>/dev/null || true
chmod 400 /etc/munge/munge.key
chown munge:munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
munged --force

cat > /etc/slurm/slurm.conf <<EOF
ClusterName=polyrsa-test
SlurmctldHost=$node
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/run/slurmctld.pid
SlurmdPidFile=$work/run/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
NodeName=$node CPUs=$cpus RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=$node Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
EOF
slurmctld
slurmd
for _ in $(seq 30); do sinfo -h -o %T 2>/dev/null | grep -q idle && break; sleep 1; done
sinfo

# the series: 6 disk packings in 3 shards, CPU backend; this cluster has no GPU and few CPUs,
# so the scripts' --gres and --cpus-per-task are overridden on sbatch's command line
cd "$work"
export POLYRSA=$polyrsa SERIES_ARGS="--backend cpu --shape disk --world 20 --collectors 6 --seed 40"
export SBATCH_FLAGS="--gres=none --cpus-per-task=1"
bash "$here/submit.sh" 3
for _ in $(seq 300); do [ -z "$(squeue -h)" ] && break; sleep 1; done
squeue
echo "--- shard logs"; cat shards/*.log
echo "--- merge log"; cat merge.log

# one run of the whole series, and the merged shards: the same packing files, byte for byte
"$polyrsa" run $SERIES_ARGS --quiet --out whole
status=0
for f in whole/packing_*.csv; do
    cmp "$f" "merged/$(basename "$f")" || status=1
done
[ "$(ls whole/packing_*.csv | wc -l)" = "$(ls merged/packing_*.csv | wc -l)" ] || status=1
if [ $status = 0 ]; then echo "merged == one run: $(ls merged/packing_*.csv | wc -l) packing files identical"; fi

# preemption: a second series whose tasks take several seconds, checkpointing every second;
# task 1 is requeued while it runs (Slurm sends SIGTERM, polyrsa saves and exits 130, the task
# goes back to the queue and resumes from its state files). The merge must still equal one run.
mkdir -p "$work/preempt" && cd "$work/preempt"
export SERIES_ARGS="--backend cpu --world 250 --collectors 4 --seed 7" CHECKPOINT_SECONDS=1
job=$(bash "$here/submit.sh" 2 | grep -o 'array job [0-9]*' | grep -o '[0-9]*')
for _ in $(seq 60); do squeue -h -t R -j "${job}_1" 2>/dev/null | grep -q . && break; sleep 0.5; done
sleep 4
echo "--- requeue of task ${job}_1 while it runs"
scontrol requeue "${job}_1"
for _ in $(seq 600); do [ -z "$(squeue -h)" ] && break; sleep 1; done
squeue
echo "--- shard logs"; cat shards/*.log
echo "--- merge log"; cat merge.log
grep -q "resum" shards/1.log && echo "task 1 resumed from its state files" || { echo "task 1 never resumed"; status=1; }
grep -q "quitting without saving" shards/1.log && { echo "task 1 was signalled twice and lost its packing"; status=1; }
"$polyrsa" run $SERIES_ARGS --quiet --out whole
for f in whole/packing_*.csv; do
    cmp "$f" "merged/$(basename "$f")" || status=1
done
[ "$(ls whole/packing_*.csv | wc -l)" = "$(ls merged/packing_*.csv | wc -l)" ] || status=1
if [ $status = 0 ]; then echo "preempted, merged == one run: $(ls merged/packing_*.csv | wc -l) packing files identical"; fi
for daemon in slurmd slurmctld munged; do pkill -x "$daemon" 2>/dev/null || true; done
exit $status
