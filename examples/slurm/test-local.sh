#!/bin/bash
# The Slurm path, tested on one machine: a localhost cluster (munged, slurmctld, slurmd started
# here, stopped on exit), the DDPG array with a tiny config, one task requeued mid-run, the
# harvest + merge as a dependent job, and the merged library compared with the one the same
# seeds give without Slurm. Needs root (it installs slurm-wlm and munge if they are missing).
#
#   bash examples/slurm/test-local.sh            # from the repository root
#   KEEP=1 bash examples/slurm/test-local.sh     # keep the work folder for a look
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
T0=$(date +%s)
say() { echo "[test-local $(($(date +%s) - T0))s] $*"; }
fail() { say "FAIL: $*"; exit 1; }

# --- 0. Slurm and munge from Debian's packages, the binary from this tree ---------------------
if ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  say "installing slurm-wlm and munge"
  install_slurm() { DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >/dev/null; }
  if ! install_slurm && ! { apt-get update -q >/dev/null && install_slurm; }; then
    # CI sets this: a machine without Debian's packages skips (loudly) rather than fails.
    [ -n "${SKIP_IF_NO_SLURM:-}" ] && { say "SKIPPED: slurm-wlm and munge could not be installed"; exit 0; }
    fail "apt-get install slurm-wlm munge failed"
  fi
fi
say "building musclepat"
cargo build --release --quiet
BIN="$ROOT/target/release/musclepat"

W=$(mktemp -d /tmp/musclepat-slurm.XXXXXX)
chmod 755 "$W"
STARTED=()
cleanup() {
  # Stop only what this script started, newest first.
  for ((i = ${#STARTED[@]} - 1; i >= 0; i--)); do
    pidfile=${STARTED[i]}
    [ -f "$pidfile" ] && kill "$(cat "$pidfile")" 2>/dev/null || true
  done
  sleep 1
  if [ -z "${KEEP:-}" ]; then rm -rf "$W"; else say "work folder kept: $W"; fi
}
trap cleanup EXIT

# --- 1. munged (the default socket, so the stock Slurm plugins find it) -----------------------
if ! munge -n </dev/null >/dev/null 2>&1; then
  say "starting munged"
  install -d -o munge -g munge -m 0755 /run/munge
  [ -f /etc/munge/munge.key ] || { dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; chown munge:munge /etc/munge/munge.key; chmod 400 /etc/munge/munge.key; }
  runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid
  STARTED+=(/run/munge/munged.pid)
  for _ in $(seq 50); do munge -n </dev/null >/dev/null 2>&1 && break; sleep 0.1; done
fi
munge -n </dev/null | unmunge >/dev/null || fail "munge does not authenticate"

# --- 2. a one-node cluster: this host, all its cores, no systemd or cgroups -------------------
NODE=$(hostname -s)
CPUS=$(nproc)
export SLURM_CONF="$W/slurm.conf"
mkdir -p "$W/state" "$W/spool"
cat >"$SLURM_CONF" <<EOF
ClusterName=musclepat-local
SlurmctldHost=$NODE
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MailProg=/bin/true
ReturnToService=2
JobRequeue=1
StateSaveLocation=$W/state
SlurmdSpoolDir=$W/spool
SlurmctldPidFile=$W/slurmctld.pid
SlurmdPidFile=$W/slurmd.pid
SlurmctldLogFile=$W/slurmctld.log
SlurmdLogFile=$W/slurmd.log
NodeName=$NODE CPUs=$CPUS State=UNKNOWN
PartitionName=local Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
say "starting slurmctld and slurmd ($NODE, $CPUS cores)"
slurmctld -f "$SLURM_CONF" -i
STARTED+=("$W/slurmctld.pid")
slurmd -f "$SLURM_CONF"
STARTED+=("$W/slurmd.pid")
for _ in $(seq 100); do
  sinfo -h -o '%T' 2>/dev/null | grep -qx idle && break
  sleep 0.2
done
sinfo -h -o '%T' | grep -qx idle || { cat "$W"/slurm*.log; fail "the node did not come up"; }

# --- 3. the DDPG array: 4 tasks, a few thousand decisions each, checkpoints to requeue from ---
SEEDS=(0 1 2 3)
STEPS=${STEPS:-12000}
TINY=(--preset quick --steps "$STEPS" --set checkpoint_every=2000 --set eval_every=0 --set ddpg.learning_starts=1000)
CLUSTER="$W/cluster"
mkdir -p "$CLUSTER/runs/array"
cd "$CLUSTER"
export BIN
export MUSCLEPAT_TRAIN_ARGS="${TINY[*]}" MUSCLEPAT_OUT=runs/array HARVEST_EPISODES=2
ARRAY=$(sbatch --parsable --array=0-3 "$ROOT/examples/slurm/ddpg_array.sbatch")
say "submitted array job $ARRAY"
MERGE=$(sbatch --parsable --dependency=afterok:"$ARRAY" "$ROOT/examples/slurm/harvest_merge.sbatch")
say "submitted harvest + merge job $MERGE (afterok:$ARRAY)"

# Requeue task 0 once it has a checkpoint and before it finishes (preemption, as a real cluster does).
ck=runs/array/seed_0/checkpoint/state.json
for _ in $(seq 600); do [ -f "$ck" ] && break; sleep 0.1; done
[ -f "$ck" ] || fail "task 0 never wrote a checkpoint"
scontrol requeue "${ARRAY}_0"
# Slurm holds a requeued job back for a while (its begin time moves ahead); start it now.
for _ in $(seq 100); do [ "$(squeue -h -j "${ARRAY}_0" -o %T 2>/dev/null)" = PENDING ] && break; sleep 0.1; done
scontrol update JobId="${ARRAY}_0" StartTime=now
say "requeued ${ARRAY}_0 after its checkpoint at step $(python3 -c "import json;print(json.load(open('$ck'))['step'])" 2>/dev/null || echo '?')"

for _ in $(seq 1800); do
  squeue -h -j "$ARRAY,$MERGE" 2>/dev/null | grep -q . || break
  sleep 1
done
squeue -h -j "$ARRAY,$MERGE" 2>/dev/null | grep -q . && fail "jobs still queued after 30 minutes"
[ -f runs/array/patterns.json ] || { tail -n 30 runs/array/slurm-*.out; fail "no merged library"; }
starts=$(grep -c '^task start' "runs/array/slurm-${ARRAY}_0.out")
[ "$starts" -ge 2 ] || fail "task 0 ran $starts time(s); the requeue did not restart it"
say "task 0 started $starts times (requeued once, resumed from its checkpoint)"

# --- 4. the same seeds without Slurm, in the same relative layout -----------------------------
PLAIN="$W/plain"
mkdir -p "$PLAIN"
cd "$PLAIN"
say "the same seeds without Slurm"
for s in "${SEEDS[@]}"; do
  # shellcheck disable=SC2086
  "$BIN" train $MUSCLEPAT_TRAIN_ARGS --seeds "$s" --out runs/array >/dev/null 2>&1
  "$BIN" harvest "runs/array/seed_$s" --episodes "$HARVEST_EPISODES" --threads 1 --out "runs/array/patterns_seed_$s.json" >/dev/null
done
"$BIN" patterns merge runs/array/patterns_seed_*.json --out runs/array/patterns.json >/dev/null

cd "$W"
cmp cluster/runs/array/patterns.json plain/runs/array/patterns.json || fail "merged libraries differ"
for s in "${SEEDS[@]}"; do
  cmp "cluster/runs/array/seed_$s/checkpoint/model.safetensors" "plain/runs/array/seed_$s/checkpoint/model.safetensors" ||
    fail "seed $s: final weights differ"
  cmp "cluster/runs/array/seed_$s/checkpoint/replay.safetensors" "plain/runs/array/seed_$s/checkpoint/replay.safetensors" ||
    fail "seed $s: final replay differs"
  # Every column but the wall-clock rate (sps): no row lost or repeated by the requeue.
  cmp <(cut -d, -f1-7,9- "cluster/runs/array/seed_$s/train.csv") <(cut -d, -f1-7,9- "plain/runs/array/seed_$s/train.csv") ||
    fail "seed $s: train.csv differs"
done
say "PASS: merged library identical to the one without Slurm ($(md5sum <cluster/runs/array/patterns.json | cut -c1-32)); final weights, replay and train.csv identical; $(grep -c . cluster/runs/array/patterns.json) lines"
"$BIN" patterns stats cluster/runs/array/patterns.json
