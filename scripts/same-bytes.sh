#!/usr/bin/env bash
# The same-bytes check: run it before and after a change meant to keep results and diff the two
# outputs (`diff before.txt after.txt` prints nothing when every byte stayed). It prints one
# "md5  name" line per artefact: runner rollouts at difficulty 0 and 2 (the 2017 observation and
# the feature frame, on the default physics and on 2026-12-24's), and the eval JSON of shipped
# agents of every learner (DDPG, DQN over patterns, PPO; final and kept weights, round 2 where
# they were judged there). Usage: scripts/same-bytes.sh [EPISODES] > before.txt (default 10).
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES="${1:-10}"
# MUSCLEPAT_BIN: a binary already built from this tree (the build is skipped).
BIN="${MUSCLEPAT_BIN:-target/release/musclepat}"
[ -n "${MUSCLEPAT_BIN:-}" ] || cargo build --release --bin musclepat -q
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
sum() { echo "$(md5sum < "$1" | cut -d' ' -f1)  $2"; }
# Eval JSON without its timings (steps_per_s, wall seconds), which no change keeps.
untimed() { python3 -c 'import json, sys
for line in sys.stdin:
    o = json.loads(line)
    print(json.dumps({k: v for k, v in o.items() if k not in ("steps_per_s", "wall_s", "seconds")}, sort_keys=True))'; }
for d in 0 2; do
  for seed in 0 1; do
    "$BIN" env rollout --env runner --difficulty "$d" --seed "$seed" --steps 300 --out "$TMP/r.csv" --actions-out "$TMP/a.csv" > /dev/null
    sum "$TMP/r.csv" "rollout difficulty $d seed $seed (41 values)"
    sum "$TMP/a.csv" "rollout difficulty $d seed $seed (actions)"
    "$BIN" env rollout --env runner --difficulty "$d" --seed "$seed" --steps 300 --features --history 1 --out "$TMP/f.csv" > /dev/null
    sum "$TMP/f.csv" "rollout difficulty $d seed $seed (features, history 1)"
    "$BIN" env rollout --env runner --difficulty "$d" --seed "$seed" --steps 300 --out "$TMP/o.csv" \
      --set runner.activation=continuous --set runner.moving_points=extrapolated --set runner.fibre_substeps=4 > /dev/null
    sum "$TMP/o.csv" "rollout difficulty $d seed $seed (physics of 2026-12-24)"
  done
done
# agent folder, and the conditions its eval.json was judged under ("" = its own)
while read -r agent conditions; do
  kinds=("")
  [ -d "agents/$agent/best" ] && kinds+=(--best)
  for best in "${kinds[@]}"; do
    "$BIN" eval --run "agents/$agent" --episodes "$EPISODES" --json $best ${conditions:+--conditions "$conditions"} | untimed > "$TMP/e.json"
    sum "$TMP/e.json" "eval agents/$agent ${best:-final} ${conditions:-own conditions}"
  done
done <<'AGENTS'
quick/seed_0
paper/seed_0
sprint-ddpg/seed_0 round2
dqn-paper/seed_0
ppo-bernoulli/seed_0 round2
sprint/seed_0 round2
AGENTS
