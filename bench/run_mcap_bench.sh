#!/usr/bin/env bash
# MCAP read-and-decode throughput and peak memory on a ROS 2 recording of about 300 MB (the
# rerun rosbag2 fixture, 28 sensor_msgs / rcl_interfaces topics, its 194 messages repeated COPIES
# times with increasing log times, zstd chunks; bench/make_mcap_bench_data.py), side by side in
# one run with what a Python user would do instead: python mcap + mcap_ros2 decoding every message
# (bench/mcap_python_decode.py). Ours is the scizor-mcap reader (its lending message cursor: chunks
# decompressed into one reused buffer, messages borrowed in place) with one schema-driven CDR decoder
# per channel (formats/mcap/examples/mcap_decode.rs). `cat` is the floor. Both must decode the
# same number of messages and bytes. Results: bench/out/mcap_results.md (copy them into
# docs/benchmarks.md).
#
#   bench/run_mcap_bench.sh              # default: COPIES=230, 44,620 messages, about 300 MB
#   COPIES=460 bench/run_mcap_bench.sh   # about 600 MB
source "$(dirname "$0")/prologue.sh"
cargo build --release --quiet --example mcap_decode -p scizor-mcap
DECODE=target/release/examples/mcap_decode
FIXTURE="${SCIZOR_FIXTURES:-../shared/fixtures}/mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap"
OUT=bench/out/mcap
mkdir -p "$OUT"
COPIES="${COPIES:-230}"
SRC="$OUT/bench.mcap"
if [ ! -f "$SRC" ] || [ "$(cat "$OUT/bench.copies" 2>/dev/null)" != "$COPIES" ]; then
    rm -f "$OUT/bench.copies"
    "$PY" bench/make_mcap_bench_data.py "$FIXTURE" "$SRC" --copies "$COPIES"
    echo "$COPIES" > "$OUT/bench.copies"
fi
BYTES=$(stat -c %s "$SRC")
MB=$(awk "BEGIN {printf \"%.1f\", $BYTES / 1e6}")
cat "$SRC" > /dev/null   # every contender starts with the input in the page cache

ROWS=()
FAILED=()
declare -A WALL
measure() {   # id, label, count messages (1/0), command...
    local id=$1 name=$2 counted=$3; shift 3
    if ! /usr/bin/time -v -o "$OUT/time.$id.txt" "$@" > "$OUT/$id.log" 2> "$OUT/$id.err"; then
        echo "$name: FAILED (bench/out/mcap/$id.err):" >&2
        tail -n 5 "$OUT/$id.err" >&2
        ROWS+=("| $name | failed | | | |")
        FAILED+=("$id")
        return 0
    fi
    local wall peak_kb msgs
    # "Elapsed (wall clock) time (h:mm:ss or m:ss): 0:01.23" -> seconds
    wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {n = split($2, p, ":"); s = 0; for (i = 1; i <= n; i++) s = s * 60 + p[i]; printf "%.2f", s}' "$OUT/time.$id.txt")
    peak_kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$OUT/time.$id.txt")
    WALL[$id]=$wall
    if [ "$counted" = 1 ]; then
        msgs=$(json "$OUT/$id.log" messages)
        msgs=$(awk "BEGIN {printf \"%.0f\", $msgs / $wall}")
    else
        msgs="-"
    fi
    ROWS+=("| $name | $wall | $(awk "BEGIN {printf \"%.0f\", $BYTES / 1e6 / $wall}") | $msgs | $(awk "BEGIN {printf \"%.0f\", $peak_kb / 1024}") |")
    echo "$name: ${wall} s, peak ${peak_kb} KB"
}
json() {   # file, key: the key of the last JSON line of file
    "$PY" -c "import json,sys; print(json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])[sys.argv[2]])" "$1" "$2"
}

measure cat "cat > /dev/null (floor)" 0 cat "$SRC"
measure python "python mcap 1.3 + mcap_ros2: iter_decoded_messages (bench/mcap_python_decode.py)" 1 \
    "$PY" bench/mcap_python_decode.py "$SRC"
measure scizor "scizor-mcap: McapFile::message_cursor + ChannelDecoder per channel (examples/mcap_decode.rs)" 1 \
    "$DECODE" "$SRC"

NOTES=()
if [[ " ${FAILED[*]} " != *" python "* && " ${FAILED[*]} " != *" scizor "* ]]; then
    PM=$(json "$OUT/python.log" messages); PB=$(json "$OUT/python.log" bytes); PS=$(json "$OUT/python.log" seconds)
    SM=$(json "$OUT/scizor.log" messages); SB=$(json "$OUT/scizor.log" bytes); SS=$(json "$OUT/scizor.log" seconds)
    if [ "$PM" != "$SM" ] || [ "$PB" != "$SB" ]; then
        NOTES+=("MISMATCH: python decoded $PM messages / $PB bytes, scizor $SM / $SB")
        FAILED+=("mismatch")
    else
        NOTES+=("Both decoded $SM messages, $(awk "BEGIN {printf \"%.1f\", $SB / 1e6}") MB of CDR payload.")
    fi
    NOTES+=("**$(awk "BEGIN {printf \"%.1f\", ${WALL[python]} / ${WALL[scizor]}}")x python mcap + mcap_ros2** in wall time (target: at least 10x); measured inside each program (open, read, decode; no interpreter start or imports): python $PS s, scizor $SS s ($(awk "BEGIN {printf \"%.1f\", $PS / $SS}")x).")
fi
{
    echo "Input: $SRC, $MB MB, zstd chunks; the rerun rosbag2 fixture ($(basename "$FIXTURE"): 194 messages on 28 topics, 1.3 MB of CDR, mostly one 640x480 rgb8 Image and one CompressedImage) x $COPIES with increasing log times"
    echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem:/ {print $2}') GB; $(date -u +%Y-%m-%d)"
    echo "Versions: $("$PY" -c 'from importlib.metadata import version as v; print("python mcap " + v("mcap") + ", mcap-ros2-support " + v("mcap-ros2-support"))'), $("$BIN" --version)"
    echo "Command: bench/run_mcap_bench.sh"
    echo
    echo "| tool | wall s | MB/s (input) | messages/s | peak RSS MB |"
    echo "|---|---|---|---|---|"
    printf '%s\n' "${ROWS[@]}"
    echo
    printf '%s\n' "${NOTES[@]}"
} | tee bench/out/mcap_results.md
if [ ${#FAILED[@]} -gt 0 ]; then
    echo "failed: ${FAILED[*]}" >&2
    exit 1
fi
