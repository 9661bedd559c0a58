#!/bin/bash
# Harvest every agent of a finished DDPG array (ddpg_array.sbatch) into its own library, then
# merge them into $OUT/patterns.json. Submit it with --dependency=afterok:<array job id>.
#
# Environment (all optional): BIN, MUSCLEPAT_OUT (as in ddpg_array.sbatch), HARVEST_EPISODES
# (episodes per agent, default 50), HARVEST_ARGS (e.g. "--difficulty 2").
#SBATCH --job-name=musclepat-harvest
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=runs/array/slurm-%j-harvest.out
set -euo pipefail
OUT=${MUSCLEPAT_OUT:-runs/array}
BIN=${BIN:-target/release/musclepat}
for agent in "$OUT"/seed_*/; do
  seed=$(basename "$agent")
  # One thread per agent keeps the episode order, and so the library, the same on any machine.
  # shellcheck disable=SC2086
  "$BIN" harvest "${agent%/}" --episodes "${HARVEST_EPISODES:-50}" --threads 1 ${HARVEST_ARGS:-} --out "$OUT/patterns_${seed}.json"
done
# (as merge.sh does; a batch script runs from the spool, away from its siblings)
"$BIN" patterns merge "$OUT"/patterns_seed_*.json --out "$OUT/patterns.json"
"$BIN" patterns stats "$OUT/patterns.json"
