#!/usr/bin/env bash
# A real single-node Slurm (Debian's slurm-wlm with munge; slurmctld and slurmd on 127.0.0.1,
# started here and stopped at the end by the PIDs they wrote) runs a sharded prune end to end
# through scripts/scizor-slurm; the result must equal the same pipeline in one process.
# Needs root (munged, slurmd). Kept out of the test command: CI's container may not let the
# daemons run; run it before calling a scale-out change done (docs/scale.md).
#
# Usage: scripts/test-slurm.sh [BIN]    (default: target/debug/scizor-convert, built if absent)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BIN=${1:-$ROOT/target/debug/scizor-convert}
PY=$ROOT/target/venv/bin/python
[ -x "$BIN" ] || cargo build
[ -x "$PY" ] || scripts/install-deps.sh
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

DIR=$(mktemp -d /tmp/scizor-slurm.XXXXXX)
HOST=$(hostname -s)
stop() {
    for pid_file in "$DIR/slurmd.pid" "$DIR/slurmctld.pid" "$DIR/munged.pid"; do
        [ -f "$pid_file" ] && kill "$(cat "$pid_file")" 2>/dev/null || true
    done
    # Bounded: at most 10 s for the daemons to go.
    for _ in $(seq 50); do
        alive=0
        for pid_file in "$DIR/slurmd.pid" "$DIR/slurmctld.pid" "$DIR/munged.pid"; do
            [ -f "$pid_file" ] && kill -0 "$(cat "$pid_file")" 2>/dev/null && alive=1
        done
        [ $alive = 0 ] && break
        sleep 0.2
    done
    rm -rf "$DIR"
}
trap stop EXIT

# munge: its own key and socket.
mkdir -p "$DIR/munge" /etc/munge
[ -f /etc/munge/munge.key ] || { head -c 1024 /dev/urandom > /etc/munge/munge.key; chmod 400 /etc/munge/munge.key; }
munged --force -S "$DIR/munge/munge.sock" --pid-file="$DIR/munged.pid" --log-file="$DIR/munged.log" \
    --seed-file="$DIR/munge/seed"

mkdir -p "$DIR/state" "$DIR/spool"
cat > "$DIR/slurm.conf" <<EOF
ClusterName=scizor
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=6917
SlurmdPort=6918
AuthType=auth/munge
AuthInfo=socket=$DIR/munge/munge.sock
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/slurmctld.log
SlurmdLogFile=$DIR/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=2 RealMemory=4000 State=UNKNOWN
PartitionName=test Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
cat > "$DIR/cgroup.conf" <<EOF
CgroupPlugin=autodetect
IgnoreSystemd=yes
EOF
export SLURM_CONF=$DIR/slurm.conf
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
# Bounded: at most 60 s for the node to come up idle.
for _ in $(seq 120); do
    sinfo -h -o %t 2>/dev/null | grep -q idle && break
    sleep 0.5
done
sinfo -h -o "%P %t %D" | grep -q idle || { echo "error: the Slurm node did not come up" >&2; cat "$DIR/slurmd.log" >&2; exit 1; }

WORK=$DIR/run
mkdir -p "$WORK"
INPUT=$ROOT/testdata/robomimic_small.hdf5
SCORING=(--train-steps 30 --builtin-embeddings --subop-remove 0.3)
started=$(date +%s.%N)
"$PY" scripts/scizor-slurm prune "$INPUT" "$WORK/sharded.hdf5" --shards 3 --partition test --wait --json \
    --bin "$BIN" --timeout 600 "${SCORING[@]}" > "$WORK/report.json"
elapsed=$(echo "$(date +%s.%N) - $started" | bc)
cat "$WORK/report.json"

# The same pipeline in one process.
"$BIN" score "$INPUT" --train-only --save-model "$WORK/model" --train-steps 30 -q
"$BIN" score "$INPUT" --model "$WORK/model" "${SCORING[@]}" --out "$WORK/scores.parquet" -q
"$BIN" prune "$INPUT" "$WORK/single.hdf5" --scores "$WORK/scores.parquet" --subop-remove 0.3 -q
"$PY" tests/interop/h5_same.py "$WORK/single.hdf5" "$WORK/sharded.hdf5" --ignore-attribute scizor_settings
echo "slurm: a 3-shard prune (train, 3-task score array, reduce, 3-task prune array, merge; afterok) equals one process (${elapsed} s)"
