#!/usr/bin/env bash
# Builds the pip wheel (python/pyproject.toml: maturin's bin bindings plus the scizor_convert
# module) into target/wheels/, with the native libraries the binary links (libhdf5, the FFmpeg
# libraries and what they link) bundled and the binary's RPATH pointed at them (maturin's
# auditwheel repair, with patchelf; then python/graft_system_libs.py for the libraries the
# manylinux policy leaves to the system), so it runs where no dev package is installed.
#   scripts/build-wheel.sh            the release binary (what `pip install` gets)
#   WHEEL_PROFILE=dev scripts/...     the test build's binary, for the packaging test
# Prints the wheel's path last. Needs what install-deps.sh --light installs, and python3-venv.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=target/venv-wheel
if ! "$VENV/bin/python" - python/requirements-build.txt 2>/dev/null <<'PY'
import sys
from importlib.metadata import version
pins = [l.split("==") for l in open(sys.argv[1]) if "==" in l and not l.startswith("#")]
sys.exit(any(version(n.strip()) != v.strip() for n, v in pins))
PY
then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check --no-cache-dir -r python/requirements-build.txt
fi
PROFILE="${WHEEL_PROFILE:-release}"
# A target folder of its own: maturin moves the binary it packages out of cargo's output (and
# patches it), which would take target/release/scizor-convert from the quick start and the
# benchmarks, or target/debug/scizor-convert from the tests.
export CARGO_TARGET_DIR="$PWD/target/wheel-build"
# maturin patches the binary in place (through cargo's hard link), so a second build would find
# it already patched and fail: the binary is linked afresh each time (the rest stays built).
PROFILE_DIR=$([ "$PROFILE" = dev ] && echo debug || echo "$PROFILE")
rm -f "$CARGO_TARGET_DIR/$PROFILE_DIR/scizor-convert"
find "$CARGO_TARGET_DIR/$PROFILE_DIR/deps" -maxdepth 1 -type f -name 'scizor_convert-*' ! -name '*.d' -delete 2>/dev/null || true
# Debian 12's glibc is 2.36: the wheel is tagged for it and newer.
OUT=target/wheels/$PROFILE
rm -rf "$OUT"
(cd python && PATH="$PWD/../$VENV/bin:$PATH" "../$VENV/bin/maturin" build --quiet --locked --profile "$PROFILE" \
    --auditwheel repair --compatibility manylinux_2_36 --out "../$OUT" >&2)
WHEEL=$(ls "$OUT"/*.whl)
# What the policy leaves to the system but a minimal machine lacks (libX11, GLib, ...).
"$VENV/bin/python" python/graft_system_libs.py "$WHEEL"
echo "$WHEEL"
