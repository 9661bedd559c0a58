#!/bin/bash
# The DDPG stage as a Slurm job array: one agent per task, each in its own run folder, each
# harvested on its own node; `merge.sh` then combines the libraries exactly (merge is
# commutative and associative, so the order tasks finish in does not matter).
#
#   sbatch --array=0-15 examples/slurm/ddpg_array.sbatch
#   # when all tasks are done:
#   bash examples/slurm/merge.sh runs/array
#SBATCH --job-name=musclepat-ddpg
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=runs/array/slurm-%A_%a.out
set -euo pipefail
SEED=${SLURM_ARRAY_TASK_ID:?run as a job array}
OUT=runs/array
BIN=${BIN:-target/release/musclepat}
mkdir -p "$OUT"
# --resume: a task that hit its wall-clock limit continues from its last checkpoint when
# resubmitted with the same array index.
"$BIN" train --preset paper --seeds "$SEED" --out "$OUT" --resume
"$BIN" harvest "$OUT/seed_$SEED" --episodes 50 --threads 1 --out "$OUT/patterns_seed_$SEED.json"
