# Sourced by the bench/run_*.sh scripts: what every benchmark needs before it measures.
# Installs the system packages and the venv, /usr/bin/time, builds the release binary, and sets
# BIN (our binary) and PY (the venv's python), from the project root.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/install-deps.sh
command -v /usr/bin/time >/dev/null || { apt-get install -y -qq time >/dev/null; }
cargo build --release --quiet
BIN=target/release/scizor-convert
PY=target/venv/bin/python
