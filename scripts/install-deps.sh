#!/usr/bin/env bash
# Installs what scizor-convert needs on Debian / Ubuntu and is missing: the system libraries
# its crates link (libhdf5 for the robomimic driver), a C toolchain, and the Python venv
# (target/venv) holding the reference clients the interop tests run: h5py, numpy, pyarrow;
# and Debian's chromium, the headless browser the `report` tests load the HTML report in.
# Safe to run again: it installs only what is absent.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(libhdf5-dev pkg-config gcc g++ make python3 python3-venv chromium)
PY_PACKAGES=(h5py==3.16.0 numpy==2.4.6 pyarrow==26.0.1)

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
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
    echo "error: cargo (Rust 1.85 or newer) is missing; install it with rustup (https://rustup.rs)" >&2
    exit 1
fi

VENV=target/venv
if ! "$VENV/bin/python" -c 'import h5py, numpy, pyarrow' 2>/dev/null; then
    echo "creating the interop venv in $VENV (${PY_PACKAGES[*]})"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check "${PY_PACKAGES[@]}"
fi
