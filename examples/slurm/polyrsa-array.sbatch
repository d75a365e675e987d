#!/bin/bash
# One shard of a polyrsa series per Slurm array task, one GPU each. Submit with submit.sh,
# which also queues the merge. Every task writes its own folder, shards/TASK; a preempted or
# requeued task resumes from its last checkpoint (--checkpoint-seconds) instead of starting
# over, and ends with the packings an uninterrupted task writes, bit for bit.
#SBATCH --job-name=polyrsa
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@120
#SBATCH --output=shards/%a.log
set -u
: "${POLYRSA:=polyrsa}"            # the polyrsa binary (cargo install --path . puts it on PATH)
: "${SERIES_ARGS:?set SERIES_ARGS, e.g. --shape fibrinogen --world 1000 --collectors 1000}"
: "${CHECKPOINT_SECONDS:=300}"
tasks=${SLURM_ARRAY_TASK_COUNT:?run as an array job (sbatch --array=1-N)}
task=${SLURM_ARRAY_TASK_ID:?}
# array ids may start at 0 or 1: the shard number is the task's place in the array
first=${SLURM_ARRAY_TASK_MIN:-1}
shard=$(( task - first + 1 ))
out=shards/$shard
# Preemption, `scontrol requeue` and scancel send SIGTERM to every process of the job, polyrsa
# included: it saves its state and exits 130, and Slurm itself requeues a preempted task. This
# shell only waits (a second TERM from here would make polyrsa quit without saving). The time
# limit's warning, USR1 to this shell alone, is passed on as TERM, and the task requeues itself.
out_of_time=0
trap 'out_of_time=1; kill -TERM "$child" 2>/dev/null' USR1
trap ':' TERM
if [ -e "$out/results.json" ] || ls "$out"/state*.bin >/dev/null 2>&1; then
    # a requeued task: go on from the state files (nothing to do if the shard is finished)
    "$POLYRSA" run --resume "$out" --checkpoint-seconds "$CHECKPOINT_SECONDS" --log-iterations &
else
    # shellcheck disable=SC2086 # SERIES_ARGS is a list of flags
    "$POLYRSA" run $SERIES_ARGS --shard "$shard/$tasks" --checkpoint-seconds "$CHECKPOINT_SECONDS" \
        --out "$out" --log-iterations &
fi
child=$!
while :; do
    wait "$child"
    rc=$?
    kill -0 "$child" 2>/dev/null || break   # a trap interrupted the wait: wait again
done
if [ "$rc" -eq 130 ] && [ "$out_of_time" = 1 ]; then
    # stopped by the time limit with its state saved: back in the queue, to resume
    scontrol requeue "${SLURM_ARRAY_JOB_ID}_${task}"
fi
exit "$rc"
