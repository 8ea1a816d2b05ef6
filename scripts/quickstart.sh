#!/usr/bin/env bash
# The README's first command: installs only what building and running scizor-convert needs
# (install-deps.sh --light: no Python, no TensorFlow), builds the release binary, and prunes the
# bundled robomimic sample (testdata/robomimic_small.hdf5, with its in-file SCIZOR scores) with
# the robomimic preset, then checks the output with the doctor.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --light
cargo build --release --quiet
BIN=target/release/scizor-convert
SAMPLE=testdata/robomimic_small.hdf5
OUT=target/quickstart-pruned.hdf5
"$BIN" info "$SAMPLE"
"$BIN" prune "$SAMPLE" "$OUT" --force
"$BIN" validate "$OUT"
