#!/bin/bash
# Merge the per-task libraries of a Slurm array run into one (see ddpg_array.sbatch).
set -euo pipefail
OUT=${1:?run folder}
BIN=${BIN:-target/release/musclepat}
"$BIN" patterns merge "$OUT"/patterns_seed_*.json --out "$OUT/patterns.json"
"$BIN" patterns stats "$OUT/patterns.json"
