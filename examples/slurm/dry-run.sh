#!/bin/bash
# Runs polyrsa-array.sbatch without Slurm (a faked array environment, scontrol stubbed): the task
# gets the time limit's warning mid-packing (USR1 to the shell alone, as --signal=B:USR1@120
# sends it), must exit 130 with its state saved and ask to be requeued, and the requeued task
# must resume and saturate. Run from an empty folder. (A requeue or a preemption signals every
# process of the job itself: local-slurm-test.sh tests that under a real Slurm.)
export SLURM_ARRAY_TASK_COUNT=2 SLURM_ARRAY_TASK_ID=1 SLURM_ARRAY_TASK_MIN=1 SLURM_ARRAY_JOB_ID=7
export POLYRSA=${POLYRSA:-polyrsa}; export SERIES_ARGS="--backend cpu --world 300 --collectors 2" CHECKPOINT_SECONDS=0
scontrol() { echo "scontrol $*"; }; export -f scontrol
mkdir -p shards
bash $(dirname "$0")/polyrsa-array.sbatch > first.log 2>&1 &
pid=$!; sleep 3; kill -USR1 $pid; wait $pid; echo "first rc=$?"; grep -E "scontrol|interrupted|resuming" first.log | head -3
bash $(dirname "$0")/polyrsa-array.sbatch > second.log 2>&1; echo "second rc=$?"; grep -E "resuming|saturated" second.log | head -3
