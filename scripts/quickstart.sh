#!/usr/bin/env bash
# The README's first command: installs what is missing, builds scizor-convert, generates a
# robomimic sample into testdata/ and prunes it with the robomimic preset.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cargo build --release --quiet
BIN=target/release/scizor-convert
SAMPLE=testdata/quickstart.hdf5
OUT=target/quickstart-pruned.hdf5
target/venv/bin/python testdata/generate_robomimic.py --out "$SAMPLE" --demos 20 --min-len 60 --max-len 120 \
    --seed 7 --image-size 84 --cameras agentview,robot0_eye_in_hand --compress gzip --with-scores
"$BIN" info "$SAMPLE"
"$BIN" prune "$SAMPLE" "$OUT" --force
"$BIN" validate "$OUT"
