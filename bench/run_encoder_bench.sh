#!/usr/bin/env bash
# Scoring throughput per frame encoder, frames per second, beside transformers' DINOv2 in
# PyTorch (the reference's encoder) on the same random-weight models and frame size, in one run.
# The PyTorch side runs in its own venv, target/venv-encoder, made on first use from
# bench/requirements-encoder.txt (torch and transformers from PyPI, about 5 GB; TORCH_PY
# overrides it with a python that has both). Results: bench/out/encoder_results.jsonl (copy
# them into docs/benchmarks.md).
#
#   bench/run_encoder_bench.sh                   # 64 frames at 224 px, small / base / large
#   FRAMES=32 SIZE=84 VARIANTS=small bench/run_encoder_bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES="${FRAMES:-64}" SIZE="${SIZE:-224}" VARIANTS="${VARIANTS:-small,base,large}"
if [ -z "${TORCH_PY:-}" ]; then
    TORCH_PY=target/venv-encoder/bin/python
    stamp=target/venv-encoder/.scizor-requirements
    if ! cmp -s bench/requirements-encoder.txt "$stamp"; then
        python3 -m venv target/venv-encoder
        target/venv-encoder/bin/pip install -q --disable-pip-version-check -r bench/requirements-encoder.txt
        cp bench/requirements-encoder.txt "$stamp"
    fi
fi
"$TORCH_PY" -c "import torch, transformers" || { echo "error: $TORCH_PY needs torch and transformers" >&2; exit 1; }
cargo build --release --quiet --example encoder_throughput
mkdir -p bench/out/encoders
OUT=bench/out/encoder_results.jsonl
: > "$OUT"
echo "# $(date -u +%F) $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); load $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT"
target/release/examples/encoder_throughput --models bench/out/encoders --frames "$FRAMES" --size "$SIZE" --variants "$VARIANTS" | tee -a "$OUT"
"$TORCH_PY" bench/dinov2_torch_throughput.py --models bench/out/encoders --frames "$FRAMES" --size "$SIZE" --variants "$VARIANTS" | tee -a "$OUT"
