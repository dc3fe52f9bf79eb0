#!/bin/bash
# A sylva recording split over 8 array tasks: a Slurm job array. Task i renders the i-th of 8
# contiguous parts of the flythrough (`sylva fly --shard-from-env` reads SLURM_ARRAY_TASK_ID,
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT, which Slurm sets). Every task writes into one
# shared folder: the frames under their global numbers and its part's budget-A-B.json and
# frames-A-B.jsonl. Submit from the repository on a shared file system:
#
#   sylva bake scenarios/demo.ron --cache cache/lightfields    # once, so tasks load the bakes
#   sbatch deploy/slurm/record.sbatch
#   sylva budget merge out/record                              # when every task is done
#
#SBATCH --job-name=sylva-record
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --mem=4G
#SBATCH --time=04:00:00
#SBATCH --output=logs/record-%A_%a.out
# SIGTERM to the step two minutes before the time limit: sylva stops after the frame in flight
# and writes the part's budget, marked interrupted (continue it with --resume out/record and
# the same --shard-from-env).
#SBATCH --signal=TERM@120
set -euo pipefail
scenario=${SCENARIO:-scenarios/demo.ron}
out=${OUT:-out/record}
mkdir -p logs "$out"
srun sylva fly "$scenario" --size 1920x1080 --shard-from-env --out "$out" --cache cache/lightfields
