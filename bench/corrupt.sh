#!/usr/bin/env bash
# The corruption campaign at scale: N seeded mutants per format (robomimic, RLDS, LeRobot, MCAP),
# each read by info, validate, convert and prune, on a release build.
#   bench/corrupt.sh N SEED        e.g. bench/corrupt.sh 300 1
# Prints one tally per format and writes them to bench/out/corrupt-N-SEED.jsonl (one JSON object
# per format: exits, crashes, hangs, unnamed errors, outputs left, inputs changed); exit 1 if any
# mutant failed, naming each. docs/reliability.md quotes the latest runs.
# PROFILE=debug runs the test build's binary instead of a release build (no second build).
set -euo pipefail
N=${1:?usage: bench/corrupt.sh N SEED}
SEED=${2:?usage: bench/corrupt.sh N SEED}
cd "$(dirname "$0")/.."
scripts/install-deps.sh >/dev/null
mkdir -p bench/out
REPORT=bench/out/corrupt-$N-$SEED.jsonl
rm -f "$REPORT"
echo "corruption campaign: $N mutants per format, seed $SEED, $(nproc) cores, $(date -u +%F)"
if ! SCIZOR_CORRUPT_N=$N SCIZOR_CORRUPT_SEED=$SEED SCIZOR_CORRUPT_REPORT=$PWD/$REPORT SCIZOR_CORRUPT_TIMEOUT_S=60 \
    cargo test $([ "${PROFILE:-release}" = release ] && echo --release) --quiet --test corruption -- \
    --nocapture --test-threads "$(nproc)"; then
    python3 bench/corrupt_table.py "$REPORT"
    echo "some mutants failed (listed above); tallies in $REPORT" >&2
    exit 1
fi
python3 bench/corrupt_table.py "$REPORT"
echo "tallies in $REPORT"
