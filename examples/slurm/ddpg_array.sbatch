#!/bin/bash
# The DDPG stage as a Slurm job array: one agent per task (the seed is the array index), each
# in its own run folder. A requeued or preempted task resumes from its last checkpoint, bit for
# bit, so the results do not depend on how often the cluster interrupted it. Then
# `harvest_merge.sbatch`, submitted with --dependency=afterok on this array, harvests every
# agent and merges the libraries exactly (merge is commutative and associative).
#
#   mkdir -p runs/array   # Slurm opens the log there before the task starts
#   ARRAY=$(sbatch --parsable --array=0-15 examples/slurm/ddpg_array.sbatch)
#   sbatch --dependency=afterok:$ARRAY examples/slurm/harvest_merge.sbatch
#
# Environment (all optional): BIN (the musclepat binary, default target/release/musclepat),
# MUSCLEPAT_OUT (run folder, default runs/array), MUSCLEPAT_TRAIN_ARGS (default
# "--preset paper"). Slurm writes the log to runs/array/slurm-<job>_<task>.out; a requeued task
# appends to it. Submit from the folder the run folder should be in.
#SBATCH --job-name=musclepat-ddpg
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=runs/array/slurm-%A_%a.out
set -euo pipefail
SEED=${SLURM_ARRAY_TASK_ID:?run as a job array}
OUT=${MUSCLEPAT_OUT:-runs/array}
BIN=${BIN:-target/release/musclepat}
mkdir -p "$OUT"
echo "task start: seed $SEED, job ${SLURM_ARRAY_JOB_ID:-?}_${SEED}, restart ${SLURM_RESTART_COUNT:-0}, $(date -u +%FT%TZ) on $(hostname -s)"
# --resume continues from the agent's checkpoint when there is one (a requeue, a resubmission
# after the time limit) and starts the agent otherwise.
# shellcheck disable=SC2086
"$BIN" train ${MUSCLEPAT_TRAIN_ARGS:---preset paper} --seeds "$SEED" --out "$OUT" --resume
echo "task done: seed $SEED"
