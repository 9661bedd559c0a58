#!/bin/bash
# Fuzz every parser a user's file reaches, each target for SECONDS (default 600), on the cores
# listed in CORES (default: one target at a time on all of them, via -fork). Corpora are seeded
# from the committed files (libraries, presets, test data) and from a tiny run's checkpoint.
# Prints one JSON object per target: executions, crashes (libFuzzer stops at the first).
#   bash fuzz/run.sh                 # from the repository root
#   SECONDS_PER_TARGET=60 bash fuzz/run.sh library_json
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"
S=${SECONDS_PER_TARGET:-600}
TARGETS=("$@")
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(library_json config_toml actions_csv train_state checkpoint open_agent)
export RUSTC_BOOTSTRAP=1 # cargo fuzz's sanitizer flags on the stable toolchain
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --quiet
(cd fuzz && cargo fuzz build -O >/dev/null 2>&1) || (cd fuzz && cargo fuzz build -O)
cargo build --release --quiet

# Seed corpora (not committed: they are rebuilt from the files they come from).
C=fuzz/corpus
mkdir -p "$C"/{library_json,config_toml,actions_csv,train_state,checkpoint,open_agent}
cp patterns/*.json "$C/library_json/"
i=0
for f in presets/*.toml; do
  for sel in 0 1 2 3; do { printf "\\x0$sel"; cat "$f"; } >"$C/config_toml/$sel-$(basename "$f")"; done
done
printf '\x04ddpg.actor_lr=3e-4\nseed=2\nrunner.difficulty=1' >"$C/config_toml/sets"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
./target/release/musclepat train --preset pendulum --steps 60 --set checkpoint_every=30 --set ddpg.learning_starts=20 --out "$T/ddpg" >/dev/null 2>&1
./target/release/musclepat dqn --env cartpole --steps 60 --set checkpoint_every=30 --set dqn.learning_starts=20 --out "$T/dqn" >/dev/null 2>&1
{ printf '\x00'; cat "$T/ddpg/seed_0/checkpoint/state.json"; } >"$C/train_state/ddpg"
{ printf '\x01'; cat "$T/dqn/seed_0/checkpoint/state.json"; } >"$C/train_state/dqn"
{ printf '\x00'; cat "$T/ddpg/seed_0/checkpoint/model.safetensors"; } >"$C/checkpoint/model"
{ printf '\x02'; cat "$T/ddpg/seed_0/checkpoint/replay.safetensors"; } >"$C/checkpoint/replay"
printf '\x01\x00\x03\x40\x00\x01\x02\x05\x01' >"$C/checkpoint/structured"
# open_agent: the first byte picks learner (x % 3), file (bit 2) and mode ((x >> 3) % 3).
for sel in 0 1 2 4 5 6 8 9 10 12 13 14 16 17 18 20 21 22; do printf "\\x$(printf %02x $sel)\x00\x10\x7f" >"$C/open_agent/$sel"; done
python3 - "$C/actions_csv" <<'PY'
import random, sys
random.seed(0)
for k in range(3):
    with open(f"{sys.argv[1]}/rows{k}.csv", "w") as f:
        f.write(",".join(f"m{i}" for i in range(18)) + "\n")
        for _ in range(20):
            f.write(",".join(f"{random.random():.3f}" for _ in range(18)) + "\n")
PY

for t in "${TARGETS[@]}"; do
  log="fuzz/$t.log"
  set +e
  (cd fuzz && cargo fuzz run -O "$t" "corpus/$t" -- -max_total_time="$S" -print_final_stats=1 -rss_limit_mb=4096 -timeout=30) >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  crashes=$(ls fuzz/artifacts/"$t"/ 2>/dev/null | grep -c '^crash-\|^oom-\|^timeout-' || true)
  echo "{\"name\":\"fuzz/$t\",\"value\":${execs:-0},\"unit\":\"executions\",\"seconds\":$S,\"exit\":$rc,\"crashes\":$crashes}"
done
