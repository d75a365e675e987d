#!/bin/bash
# Joins the shards of a finished array job into merged/ (what one run of the series writes),
# then analyses it. Queued by submit.sh to run after every array task succeeded.
#SBATCH --job-name=polyrsa-merge
#SBATCH --cpus-per-task=8
#SBATCH --time=00:30:00
#SBATCH --output=merge.log
set -eu
: "${POLYRSA:=polyrsa}"
# shards/*/: the folders only (the tasks' logs, shards/N.log, sit beside them)
"$POLYRSA" merge shards/*/ --out merged
"$POLYRSA" analyze merged
