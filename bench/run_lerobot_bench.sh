#!/usr/bin/env bash
# LeRobot v3.0 writing and frame reading, side by side in one run on the same generated robomimic
# file (bench/make_lerobot_bench_data.py: DEMOS demos of STEPS steps, two 84x84 cameras whose light
# sweeps across the frame): robomimic HDF5 -> LeRobot with lerobot's own writer (bench/lerobot_writer.py
# write: create / add_frame / save_episode, libsvtav1 as lerobot defaults to) against
# `scizor-convert convert IN OUT --to lerobot`, then every frame read back with lerobot's loader
# (PyAV and torchcodec backends) against our reader (RUST_READ_CMD). Every output is then checked with
# tests/interop/check_lerobot.py check --decode-all (not timed), and scizor-convert's output is also
# read by lerobot's loader. Results: bench/out/lerobot_results.md (copy them into docs/benchmarks.md).
#
#   bench/run_lerobot_bench.sh                       # default: 20 demos x 150 steps, 2 cameras
#   DEMOS=100 STEPS=300 bench/run_lerobot_bench.sh
#   VCODEC=h264 bench/run_lerobot_bench.sh           # lerobot's writer with another encoder
#
# Needs the lerobot venv (target/venv-lerobot, made by scripts/check-lerobot.sh, which this runs).
# This does what bench/prologue.sh does, except that a failing `cargo build` does not stop it: the
# Rust LeRobot writer may not be ready, and the lerobot numbers are printed all the same.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
command -v /usr/bin/time >/dev/null || { apt-get install -y -qq time >/dev/null; }
mkdir -p bench/out/lerobot
scripts/check-lerobot.sh > bench/out/lerobot_venv.log 2>&1 \
    || { cat bench/out/lerobot_venv.log >&2; echo "the lerobot venv is not usable" >&2; exit 1; }   # creates or verifies it
BIN=target/release/scizor-convert
PY=target/venv/bin/python
LPY=target/venv-lerobot/bin/python
CHECK="$PY tests/interop/check_lerobot.py"
BUILD_OK=1
cargo build --release --quiet > bench/out/lerobot_build.log 2>&1 || BUILD_OK=0
cargo build --release --quiet -p scizor-lerobot --example lerobot_read >> bench/out/lerobot_build.log 2>&1 || BUILD_OK=0

# Our reader, given the dataset root as its last argument: formats/lerobot/examples/lerobot_read.rs
# opens the dataset, decodes every frame of every camera (lerobot's timestamp rule), episodes in
# parallel, and prints a JSON line.
RUST_READ_CMD="${RUST_READ_CMD:-target/release/examples/lerobot_read}"

OUT=bench/out/lerobot
mkdir -p "$OUT"
DEMOS="${DEMOS:-20}"
STEPS="${STEPS:-150}"
VCODEC="${VCODEC:-libsvtav1}"
FRAMES=$((DEMOS * STEPS))
SRC="$OUT/bench.hdf5"
if [ ! -f "$SRC" ] || [ "$(cat "$OUT/bench.params" 2>/dev/null)" != "$DEMOS $STEPS" ]; then
    rm -f "$OUT/bench.params"
    "$PY" bench/make_lerobot_bench_data.py "$SRC" --demos "$DEMOS" --steps "$STEPS"
    echo "$DEMOS $STEPS" > "$OUT/bench.params"
fi
MB=$(awk "BEGIN {printf \"%.1f\", $(stat -c %s "$SRC") / 1e6}")
rm -rf "$OUT/lerobot" "$OUT/scizor" "$OUT/cache"
cat "$SRC" > /dev/null   # every contender starts with the input in the page cache
export SVT_LOG=1         # SVT-AV1: errors only
export HF_HUB_OFFLINE=1 HF_DATASETS_CACHE="$OUT/cache" HF_LEROBOT_HOME="$OUT/cache/lerobot"

WRITE_ROWS=()
READ_ROWS=()
FAILED=()
measure() {   # table (write|read), id, label, command...
    local table=$1 id=$2 name=$3; shift 3
    sync
    if ! /usr/bin/time -f "%e %M" -o "$OUT/time.$id.txt" "$@" > "$OUT/$id.log" 2>&1; then
        echo "$name: FAILED ($OUT/$id.log):" >&2
        tail -n 5 "$OUT/$id.log" >&2
        local why
        why=$(grep -v '^\s*$' "$OUT/$id.log" | tail -n 1 | tr '|' '/' | cut -c 1-160)
        if [ "$table" = write ]; then WRITE_ROWS+=("| $name | FAILED: $why ($OUT/$id.log) | | | | |")
        else READ_ROWS+=("| $name | FAILED: $why ($OUT/$id.log) | | | | |"); fi
        FAILED+=("$id")
        return 0
    fi
    local wall peak_kb inner
    read -r wall peak_kb < <(tail -n 1 "$OUT/time.$id.txt")
    # the tool's own timing when it prints one (a JSON line with "seconds"): without interpreter start-up
    inner=$("$PY" -c "import json,sys
for line in reversed(open(sys.argv[1]).read().splitlines()):
    try: print(json.loads(line)['seconds']); break
    except Exception: pass" "$OUT/$id.log" 2>/dev/null || true)
    local peak_mb fps
    peak_mb=$(awk "BEGIN {printf \"%.0f\", $peak_kb / 1024}")
    fps=$(awk "BEGIN {printf \"%.0f\", $FRAMES / $wall}")
    if [ "$table" = write ]; then
        local size
        size=$(du -sb "$OUT/$id" 2>/dev/null | cut -f1 || echo 0)
        WRITE_ROWS+=("| $name | $wall | ${inner:--} | $fps | $peak_mb | $(awk "BEGIN {printf \"%.2f\", $size / 1e6}") |")
    else
        READ_ROWS+=("| $name | $wall | ${inner:--} | $fps | $(awk "BEGIN {printf \"%.0f\", 2 * $FRAMES / $wall}") | $peak_mb |")
    fi
    echo "$name: ${wall} s (inner ${inner:--} s), peak ${peak_kb} KB"
}

# --- writing ------------------------------------------------------------------------------
measure write lerobot "lerobot $("$LPY" -c 'from importlib.metadata import version; print(version("lerobot"))') writer ($VCODEC, bench/lerobot_writer.py)" \
    "$LPY" bench/lerobot_writer.py write "$SRC" "$OUT/lerobot" --vcodec "$VCODEC"
if [ "$BUILD_OK" = 1 ]; then
    measure write scizor "scizor-convert convert --to lerobot" "$BIN" convert "$SRC" "$OUT/scizor" --to lerobot --quiet
else
    echo "scizor-convert: cargo build --release FAILED (bench/out/lerobot_build.log); its rows are skipped" >&2
    tail -n 5 bench/out/lerobot_build.log >&2
    WRITE_ROWS+=("| scizor-convert convert --to lerobot | not built (cargo build failed, bench/out/lerobot_build.log) | | | | |")
    FAILED+=("build")
fi

# --- checks (not timed) -------------------------------------------------------------------
CHECKS=()
for id in lerobot scizor; do
    [ -d "$OUT/$id" ] || continue
    [[ " ${FAILED[*]} " == *" $id "* ]] && continue
    if $CHECK check "$OUT/$id" --decode-all --expect-episodes "$DEMOS" --expect-frames "$FRAMES" \
        > "$OUT/$id.check.log" 2> "$OUT/$id.check.err"; then
        CHECKS+=("$id: check_lerobot.py check --decode-all: $(cat "$OUT/$id.check.log")")
    else
        CHECKS+=("$id: check_lerobot.py check FAILED: $(head -c 600 "$OUT/$id.check.log")")
        FAILED+=("$id.check")
    fi
done

# --- reading ------------------------------------------------------------------------------
if [ -d "$OUT/lerobot" ] && [[ " ${FAILED[*]} " != *" lerobot "* ]]; then
    for backend in pyav torchcodec; do
        measure read "read_$backend" "lerobot loader, video_backend=$backend, dataset[i] for every i (lerobot's output)" \
            "$LPY" bench/lerobot_writer.py read "$OUT/lerobot" --video-backend "$backend"
    done
    if [ -n "$RUST_READ_CMD" ]; then
        # shellcheck disable=SC2086  # RUST_READ_CMD is a command line
        measure read read_scizor "scizor-convert reader ($RUST_READ_CMD, lerobot's output)" $RUST_READ_CMD "$OUT/lerobot"
    else
        READ_ROWS+=("| scizor-convert reader | TODO: set RUST_READ_CMD | | | | |")
    fi
fi
if [ -d "$OUT/scizor" ] && [[ " ${FAILED[*]} " != *" scizor "* ]]; then
    measure read read_pyav_scizor "lerobot loader, video_backend=pyav (scizor-convert's output)" \
        "$LPY" bench/lerobot_writer.py read "$OUT/scizor" --video-backend pyav
fi

VERSIONS=$("$LPY" -c 'from importlib.metadata import version as v; print(", ".join(f"{p} {v(p)}" for p in ("lerobot", "torch", "av", "torchcodec")))')
{
    echo "Input: $SRC, $MB MB, $DEMOS demos x $STEPS steps = $FRAMES frames, 2 cameras 84x84 (bench/make_lerobot_bench_data.py; $((2 * FRAMES)) camera frames)"
    echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem:/ {print $2}') GB; $(date -u +%Y-%m-%d)"
    echo "Versions: $VERSIONS; $([ "$BUILD_OK" = 1 ] && "$BIN" --version || echo 'scizor-convert not built')"
    echo "Command: bench/run_lerobot_bench.sh (DEMOS=$DEMOS STEPS=$STEPS VCODEC=$VCODEC)"
    echo
    echo "Writing robomimic HDF5 -> LeRobot v3.0 (wall includes interpreter start-up and imports; inner: the tool's own timing)"
    echo
    echo "| writer | wall s | inner s | frames/s | peak RSS MB | output MB |"
    echo "|---|---|---|---|---|---|"
    printf '%s\n' "${WRITE_ROWS[@]}"
    echo
    echo "Reading every frame (each frame: both cameras decoded)"
    echo
    echo "| reader | wall s | inner s | frames/s | camera frames/s | peak RSS MB |"
    echo "|---|---|---|---|---|---|"
    printf '%s\n' "${READ_ROWS[@]}"
    echo
    printf '%s\n' "${CHECKS[@]}"
} | tee bench/out/lerobot_results.md
if [ ${#FAILED[@]} -gt 0 ]; then
    echo "failed: ${FAILED[*]}" >&2
    exit 1
fi
