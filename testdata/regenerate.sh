#!/usr/bin/env bash
# Regenerates the committed robomimic fixtures byte-for-byte (see testdata/README.md).
# Needs the venv: python3 -m venv target/venv && target/venv/bin/pip install h5py numpy pyarrow
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-target/venv/bin/python}"
GEN=testdata/generate_robomimic.py

"$PY" "$GEN" --out testdata/robomimic_small.hdf5 --demos 12 --min-len 30 --max-len 60 --seed 0 \
    --image-size 84 --cameras agentview,robot0_eye_in_hand --compress gzip --image-noise 0 \
    --with-scores --shuffle-names --sidecar testdata/robomimic_small_scores.parquet

"$PY" "$GEN" --out testdata/robomimic_libero_small.hdf5 --variant libero --demos 4 --min-len 40 --max-len 60 \
    --seed 1 --image-size 32 --cameras agentview --compress lzf --image-noise 0

"$PY" "$GEN" --out testdata/robomimic_mimicgen_small.hdf5 --variant mimicgen --demos 3 --min-len 30 --max-len 45 \
    --seed 2 --image-size 32 --cameras agentview --compress none --image-noise 0
