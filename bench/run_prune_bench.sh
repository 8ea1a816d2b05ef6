#!/usr/bin/env bash
# prune throughput and peak memory on a generated robomimic-layout file of >= 1 GB with 84x84
# images (gzip, h5py's automatic chunking, in-file SCIZOR scores), side by side in one run with
# the tools a user would use instead: a plain copy of the file, and a short h5py script doing
# the same cut (bench/prune_h5py.py, fed the plan scizor-convert made). Also times the lossless
# `convert` against cp. Results: bench/out/results.md (copy them into docs/benchmarks.md).
#
#   bench/run_prune_bench.sh            # default: 100 demos of 200-300 steps, about 1.05 GB
#   DEMOS=300 bench/run_prune_bench.sh  # about 3.2 GB
source "$(dirname "$0")/prologue.sh"
OUT=bench/out
mkdir -p "$OUT"
SRC="$OUT/bench.hdf5"
DEMOS="${DEMOS:-100}"
if [ ! -f "$SRC" ] || [ "$(cat "$OUT/bench.demos" 2>/dev/null)" != "$DEMOS" ]; then
    "$PY" testdata/generate_robomimic.py --out "$SRC" --demos "$DEMOS" --min-len 200 --max-len 300 \
        --compress gzip --with-scores --seed 3
    echo "$DEMOS" > "$OUT/bench.demos"
fi
BYTES=$(stat -c %s "$SRC")
MB=$(awk "BEGIN {printf \"%.1f\", $BYTES / 1e6}")
rm -f "$OUT"/cp.hdf5 "$OUT"/scizor.hdf5 "$OUT"/h5py.hdf5 "$OUT"/convert.hdf5 "$OUT"/light.hdf5
cat "$SRC" > /dev/null   # every contender starts with the input in the page cache

ROWS=()
measure() {   # id, label, command...
    local id=$1 name=$2; shift 2
    /usr/bin/time -f "%e %M" -o "$OUT/time.txt" "$@" > "$OUT/$id.log"
    read -r wall peak_kb < "$OUT/time.txt"
    ROWS+=("| $name | $wall | $(awk "BEGIN {printf \"%.0f\", $BYTES / 1e6 / $wall}") | $(awk "BEGIN {printf \"%.0f\", $peak_kb / 1024}") |")
    echo "$name: ${wall} s, peak ${peak_kb} KB"
}

measure cp "cp" cp "$SRC" "$OUT/cp.hdf5"
measure prune "scizor-convert prune (robomimic preset)" "$BIN" prune "$SRC" "$OUT/scizor.hdf5" --plan-out "$OUT/plan.json" --json --quiet
measure h5py "h5py script, same plan (bench/prune_h5py.py)" "$PY" bench/prune_h5py.py "$SRC" "$OUT/h5py.hdf5" --plan "$OUT/plan.json"
measure light "scizor-convert prune, light (--subop-remove 0.01 --dedup-remove 0)" "$BIN" prune "$SRC" "$OUT/light.hdf5" --subop-remove 0.01 --dedup-remove 0 --json --quiet
measure convert "scizor-convert convert (lossless copy)" "$BIN" convert "$SRC" "$OUT/convert.hdf5" --quiet

SUMMARY=$("$PY" -c "import json,sys; s=json.load(open(sys.argv[1])); print(f\"{s['transitions_in']} transitions in, {s['transitions_kept']} kept, {s['context_frames']} context, {s['episodes_in']} demos in, {s['episodes_out']} out, {s['episodes_copied_whole']} copied whole\")" "$OUT/prune.log" 2>/dev/null || true)
{
    echo "Input: $SRC, $MB MB, $DEMOS demos (84x84 x 2 cameras in obs and next_obs, gzip level 4, h5py chunks)"
    [ -n "$SUMMARY" ] && echo "Plan: $SUMMARY"
    LIGHT=$("$PY" -c "import json,sys; s=json.load(open(sys.argv[1])); print(f\"{s['episodes_in'] - s['episodes_copied_whole']} of {s['episodes_in']} demos cut\")" "$OUT/light.log" 2>/dev/null || true)
    [ -n "$LIGHT" ] && echo "Light plan: $LIGHT"
    echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem:/ {print $2}') GB; $(date -u +%Y-%m-%d)"
    echo "Command: bench/run_prune_bench.sh"
    echo
    echo "| tool | wall s | MB/s (input) | peak RSS MB |"
    echo "|---|---|---|---|"
    printf '%s\n' "${ROWS[@]}"
    echo
    echo "Output sizes: scizor $(stat -c %s "$OUT/scizor.hdf5") B, h5py $(stat -c %s "$OUT/h5py.hdf5") B, convert $(stat -c %s "$OUT/convert.hdf5") B"
} | tee "$OUT/results.md"
