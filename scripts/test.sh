#!/usr/bin/env bash
# The whole test suite: rustfmt and clippy (warnings are errors), unit tests, the end-to-end
# tests that run the real binary on ../shared/fixtures and testdata/, and the interop checks with
# h5py / numpy / pyarrow / tensorflow-datasets / mcap / PyAV, and the policy benchmark's smoke test
# (robosuite).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
# The simulator venv of the policy benchmark's smoke test (tests/policy_smoke.rs): robosuite and
# mujoco, no torch (bench/policy/requirements-sim.txt).
bench/policy/venv.sh sim > /dev/null
if [ ! -d ../shared/fixtures ] && [ -z "${SCIZOR_FIXTURES:-}" ]; then
    echo "error: ../shared/fixtures not found beside the project (set SCIZOR_FIXTURES)" >&2
    exit 1
fi
# The habits of the house: formatting and lints are part of the suite, not advice.
for component in rustfmt clippy; do
    if ! cargo "${component/rustfmt/fmt}" --version >/dev/null 2>&1; then
        rustup component add "$component"
    fi
done
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo test --workspace --all-targets "$@"
