#!/bin/bash
# Usage: SERIES_ARGS="--shape disk --world 1000 --collectors 200" ./submit.sh TASKS
# Queues TASKS shards (one GPU each) and the merge that runs once all of them succeeded.
set -eu
tasks=${1:?number of shards (array tasks)}
mkdir -p shards
# SBATCH_FLAGS: more sbatch flags for both jobs, which win over the scripts' own (e.g.
# "--partition=gpu --account=lab"; the local test gives "--gres=none --cpus-per-task=1")
# shellcheck disable=SC2086 # SBATCH_FLAGS is a list of flags
job=$(sbatch --parsable ${SBATCH_FLAGS:-} --array=1-"$tasks" --export=ALL "$(dirname "$0")/polyrsa-array.sbatch")
# shellcheck disable=SC2086
sbatch ${SBATCH_FLAGS:-} --dependency=afterok:"${job%%;*}" --export=ALL "$(dirname "$0")/merge.sbatch"
echo "array job $job: $tasks shards into shards/, merged into merged/"
