#!/usr/bin/env bash
# The whole test suite: unit tests, the end-to-end tests that run the real binary on
# ../shared/fixtures and testdata/, and the interop checks with h5py / numpy / pyarrow.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
if [ ! -d ../shared/fixtures ] && [ -z "${SCIZOR_FIXTURES:-}" ]; then
    echo "error: ../shared/fixtures not found beside the project (set SCIZOR_FIXTURES)" >&2
    exit 1
fi
cargo test --workspace --all-targets "$@"
