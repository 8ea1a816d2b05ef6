#!/usr/bin/env bash
# Installs what scizor-convert needs on Debian / Ubuntu and is missing.
#
#   scripts/install-deps.sh --light   what building and running the tool needs: the system
#                                     libraries its crates link (libhdf5, the FFmpeg dev libraries),
#                                     libclang for the FFmpeg bindings, pkg-config, a C toolchain.
#                                     The quick start's first command uses this.
#   scripts/install-deps.sh           also what the test suite needs: the Python venv (target/venv)
#                                     holding the reference clients the interop tests run: h5py,
#                                     numpy, pyarrow, tensorflow-cpu and tensorflow-datasets (the
#                                     RLDS checks), mcap and mcap-ros2-support (the MCAP checks), av
#                                     (PyAV, its wheel bundling FFmpeg with libdav1d and libsvtav1: the
#                                     LeRobot video checks of tests/interop/check_lerobot.py), ray (the
#                                     sharded runs on a local Ray cluster, tests/cluster.rs); Debian's
#                                     chromium, the headless browser the `report` tests load the HTML
#                                     report in; and Mesa's EGL, with which mujoco renders the policy
#                                     benchmark's camera on the CPU (bench/policy/).
# Safe to run again: it installs only what is absent.
set -euo pipefail
cd "$(dirname "$0")/.."

# FFmpeg's dev libraries (ffmpeg-next links the system FFmpeg: libsvtav1 encodes AV1 as lerobot
# does, libdav1d decodes it) and libclang (ffmpeg-sys-next generates its bindings with bindgen).
LIGHT=0
[ "${1:-}" = "--light" ] && LIGHT=1
APT_PACKAGES=(ca-certificates libhdf5-dev pkg-config gcc g++ make
    libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libswresample-dev libavfilter-dev libavdevice-dev
    clang libclang-dev)
if [ "$LIGHT" = 0 ]; then
    APT_PACKAGES+=(python3 python3-venv chromium libegl1 libegl-mesa0 libgl1-mesa-dri)
fi
PY_PACKAGES=(numpy==2.4.6 pyarrow==26.0.1 tensorflow-cpu==2.21.0 tensorflow-datasets==4.9.10 mcap==1.3.0 mcap-ros2-support==0.5.7 av==18.1.1
    ray==2.60.0)
# tensorflow-cpu 2.21.0 declares h5py<3.15 (for Keras model files, which nothing here uses), but the
# robomimic fixtures are written with h5py 3.16.0 (HDF5 2.0.0, testdata/README.md): pip resolves the
# rest first and h5py 3.16.0 goes in over it (TF and TFDS were checked to work with it).
H5PY=h5py==3.16.0

missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    # python3 may come from elsewhere (pyenv); only ask apt for it when there is none.
    case "$pkg" in
        python3) command -v python3 >/dev/null && continue ;;
        python3-venv) python3 -c 'import venv, ensurepip' 2>/dev/null && continue ;;
    esac
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "installing: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    # The downloaded .debs are not kept: CI's disk is small (see .ci/run).
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -o APT::Keep-Downloaded-Packages=false \
        "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
    echo "error: cargo (Rust 1.85 or newer) is missing; install it with rustup (https://rustup.rs)" >&2
    exit 1
fi

[ "$LIGHT" = 1 ] && exit 0

VENV=target/venv
# Up to date when every pin is installed at its version and the light modules import (importing
# tensorflow takes seconds, so for it the installed version is what is checked).
if ! "$VENV/bin/python" - "$H5PY" "${PY_PACKAGES[@]}" 2>/dev/null <<'EOF'
import sys
from importlib.metadata import version
import h5py, numpy, pyarrow  # noqa: F401
sys.exit(any(version(name) != want for name, want in (pin.split("==") for pin in sys.argv[1:])))
EOF
then
    echo "creating or updating the interop venv in $VENV ($H5PY ${PY_PACKAGES[*]})"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check --no-cache-dir "${PY_PACKAGES[@]}"
    "$VENV/bin/pip" install -q --disable-pip-version-check --no-cache-dir --no-deps "$H5PY" 2>&1 \
        | { grep -v -e "dependency resolver does not currently" -e "requires h5py<" || true; } >&2
fi
