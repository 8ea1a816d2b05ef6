#!/usr/bin/env bash
# RLDS (TFDS TFRecord) rewrite throughput and peak memory on a generated dataset of about 500 MB
# (the Octo debug Bridge set, 4 JPEG cameras at 64x64, repeated COPIES times per split over ~64 MB
# shards), side by side in one run with what a user would do instead: read and rewrite it with
# tf.data + protobuf (bench/rlds_tf_rewrite.py), and a plain `cp -r` as the floor. Every output is
# then loaded with TFDS (tests/interop/check_rlds.py loads). Results: bench/out/rlds_results.md
# (copy them into docs/benchmarks.md).
#
#   bench/run_rlds_bench.sh              # default: COPIES=72, 2 x 1800 episodes, about 500 MB
#   COPIES=144 bench/run_rlds_bench.sh   # about 1 GB
source "$(dirname "$0")/prologue.sh"
CHECK="$PY tests/interop/check_rlds.py"
FIXTURE="${SCIZOR_FIXTURES:-../shared/fixtures}/rlds/octo_bridge_debug/bridge_dataset/1.0.0"
OUT=bench/out/rlds
mkdir -p "$OUT"
COPIES="${COPIES:-72}"
SRC_ROOT="$OUT/src"
SRC="$SRC_ROOT/bridge_dataset/1.0.0"
if [ ! -f "$SRC/dataset_info.json" ] || [ "$(cat "$OUT/bench.copies" 2>/dev/null)" != "$COPIES" ]; then
    rm -f "$OUT/bench.copies"
    "$PY" bench/make_rlds_bench_data.py "$FIXTURE" "$SRC_ROOT" --copies "$COPIES"
    $CHECK loads "$SRC" --expect-split "train=$((25 * COPIES))" --expect-split "val=$((25 * COPIES))" \
        --expect-steps "train=$((250 * COPIES))" --expect-steps "val=$((250 * COPIES))"
    echo "$COPIES" > "$OUT/bench.copies"
fi
BYTES=$(du -sb "$SRC" | cut -f1)
MB=$(awk "BEGIN {printf \"%.1f\", $BYTES / 1e6}")
EPISODES=$((50 * COPIES))
rm -rf "$OUT/tf" "$OUT/scizor" "$OUT/cp" "$OUT/scizor_reencode"
cat "$SRC"/* > /dev/null   # every contender starts with the input in the page cache

ROWS=()
FAILED=()
measure() {   # id, label, command...
    local id=$1 name=$2; shift 2
    sync   # the previous contender's dirty pages are written back before the clock starts
    if ! /usr/bin/time -f "%e %M" -o "$OUT/time.$id.txt" "$@" > "$OUT/$id.log" 2>&1; then
        echo "$name: FAILED (bench/out/rlds/$id.log):" >&2
        tail -n 5 "$OUT/$id.log" >&2
        ROWS+=("| $name | failed | | | |")
        FAILED+=("$id")
        return 0
    fi
    local wall peak_kb
    read -r wall peak_kb < <(tail -n 1 "$OUT/time.$id.txt")
    ROWS+=("| $name | $wall | $(awk "BEGIN {printf \"%.0f\", $BYTES / 1e6 / $wall}") | $(awk "BEGIN {printf \"%.0f\", $EPISODES / $wall}") | $(awk "BEGIN {printf \"%.0f\", $peak_kb / 1024}") |")
    echo "$name: ${wall} s, peak ${peak_kb} KB"
}

measure cp "cp -r" cp -r "$SRC" "$OUT/cp"
measure tf "TensorFlow: tf.data + Example re-serialize (bench/rlds_tf_rewrite.py)" \
    "$PY" bench/rlds_tf_rewrite.py "$SRC" "$OUT/tf/bridge_dataset/1.0.0"
measure scizor "scizor-convert convert --to rlds (unchanged episodes: stored payloads, CRC-checked)" \
    "$BIN" convert "$SRC" "$OUT/scizor" --to rlds --force --quiet
# Every episode decoded, its action re-formed by the OXE profile and re-encoded: the path a
# prune takes for every cut episode.
measure scizor_reencode "scizor-convert convert --unify-actions (every Example decoded and re-encoded)" \
    "$BIN" convert "$SRC" "$OUT/scizor_reencode" --to rlds --unify-actions --force --quiet

# Each output must load in TFDS with every episode (not timed).
CHECKS=()
for id in tf scizor scizor_reencode; do
    dir="$OUT/$id/bridge_dataset/1.0.0"
    [[ " ${FAILED[*]} " == *" $id "* ]] && continue
    if $CHECK loads "$dir" --expect-split "train=$((25 * COPIES))" --expect-split "val=$((25 * COPIES))" \
        > "$OUT/$id.loads.log" 2>&1; then
        CHECKS+=("$id: TFDS loads $(cat "$OUT/$id.loads.log")")
    else
        CHECKS+=("$id: TFDS check FAILED, see bench/out/rlds/$id.loads.log")
        FAILED+=("$id.loads")
    fi
done

TF_INNER=$("$PY" -c "import json,sys; print(json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])['seconds'])" "$OUT/tf.log" 2>/dev/null || true)
{
    echo "Input: $SRC, $MB MB, $EPISODES episodes of 10 steps in $(ls "$SRC" | grep -c tfrecord) shards (Octo debug Bridge set x $COPIES per split: 4 JPEG 64x64 cameras, 512-float language embedding per step)"
    echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem:/ {print $2}') GB; $(date -u +%Y-%m-%d)"
    echo "Versions: $("$PY" -c 'from importlib.metadata import version as v; print("tensorflow-cpu " + v("tensorflow-cpu") + ", protobuf " + v("protobuf"))'), $("$BIN" --version)"
    echo "Command: bench/run_rlds_bench.sh"
    echo
    echo "| tool | wall s | MB/s (input) | episodes/s | peak RSS MB |"
    echo "|---|---|---|---|---|"
    printf '%s\n' "${ROWS[@]}"
    echo
    [ -n "$TF_INNER" ] && echo "The TensorFlow wall time includes importing TensorFlow; its read-parse-write loop alone took $TF_INNER s."
    printf '%s\n' "${CHECKS[@]}"
} | tee bench/out/rlds_results.md
if [ ${#FAILED[@]} -gt 0 ]; then
    echo "failed: ${FAILED[*]}" >&2
    exit 1
fi
