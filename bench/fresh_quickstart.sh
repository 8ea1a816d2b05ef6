#!/usr/bin/env bash
# Times the README's first command (scripts/quickstart.sh) on a fresh Debian 12: a debootstrap
# minbase root in ROOT (default /work/fresh/root, made if absent) with nothing but the Rust
# toolchain (this machine's, bind-mounted read-only, as rustup would have installed it) and a
# clone of the repository; crates are fetched anew (an empty CARGO_HOME). Prints
# quickstart_seconds=N at the end. Needs root, debootstrap and the network (Debian's mirror,
# crates.io). A workplace CA in /usr/local/share/ca-certificates is copied in, as a machine of
# that network would have it.
#   bench/fresh_quickstart.sh [REPO] [ROOT]
set -euo pipefail
REPO="${1:-$(cd "$(dirname "$0")/.." && pwd)}"
R="${2:-/work/fresh/root}"
TOOLCHAIN="$(rustc --print sysroot)"
if [ ! -x "$R/usr/bin/apt-get" ]; then
    command -v debootstrap >/dev/null || apt-get install -y -qq debootstrap
    mkdir -p "$R"
    debootstrap --variant=minbase bookworm "$R" http://deb.debian.org/debian
fi
for m in proc sys dev dev/pts; do mountpoint -q "$R/$m" || mount --bind "/$m" "$R/$m"; done
trap 'for m in opt/rust dev/pts dev sys proc; do umount "$R/$m" 2>/dev/null || true; done' EXIT
mkdir -p "$R/opt/rust"
mountpoint -q "$R/opt/rust" || mount --bind -o ro "$TOOLCHAIN" "$R/opt/rust"
cp /etc/resolv.conf "$R/etc/resolv.conf"
if ls /usr/local/share/ca-certificates/*.crt >/dev/null 2>&1; then
    mkdir -p "$R/usr/local/share/ca-certificates"
    cp /usr/local/share/ca-certificates/*.crt "$R/usr/local/share/ca-certificates/"
fi
rm -rf "$R/root/scizor-convert" "$R/root/.cargo"
git clone -q "$REPO" "$R/root/scizor-convert"
chroot "$R" /usr/bin/env -i HOME=/root PATH=/opt/rust/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    CARGO_HOME=/root/.cargo bash -c '
        command -v update-ca-certificates >/dev/null && update-ca-certificates >/dev/null 2>&1 || true
        cd /root/scizor-convert && start=$(date +%s) && bash scripts/quickstart.sh &&
        echo "quickstart_seconds=$(( $(date +%s) - start ))" &&
        ls -l target/release/scizor-convert'
