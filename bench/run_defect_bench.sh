#!/usr/bin/env bash
# Does the default curation pipeline remove injected defects? Generates the labelled defect
# benchmark (bench/generate_defects.py), scores it with the default pipeline (the built-in
# progress model trained on it, watching the camera and the robot state, built-in chunk
# embeddings, robomimic preset), with the camera alone, and with a perfect progress model
# (bench/oracle_probs.py) as the upper bound, then evaluates each (bench/eval_defects.py). Results: bench/out/defects_results.md.
source "$(dirname "$0")/prologue.sh"
OUT=bench/out
mkdir -p "$OUT"
[ -f "$OUT/defects.hdf5" ] || "$PY" bench/generate_defects.py --out "$OUT/defects.hdf5" --labels "$OUT/defects_labels.parquet"
rm -rf "$OUT/defects_scores.parquet" "$OUT/oracle_scores.parquet" "$OUT/defects_model"
/usr/bin/time -f "%e" -o "$OUT/defects_time.txt" "$BIN" score "$OUT/defects.hdf5" --out "$OUT/defects_scores.parquet" \
    --save-model "$OUT/defects_model" --quiet > /dev/null
# The camera alone, as the reference's model watches (no robot state).
rm -rf "$OUT/camera_only_scores.parquet"
/usr/bin/time -f "%e" -o "$OUT/camera_only_time.txt" "$BIN" score "$OUT/defects.hdf5" --out "$OUT/camera_only_scores.parquet" \
    --progress-state none --quiet > /dev/null
"$PY" bench/oracle_probs.py "$OUT/defects_labels.parquet" "$OUT/oracle_probs.parquet"
"$BIN" score "$OUT/defects.hdf5" --out "$OUT/oracle_scores.parquet" --probs "$OUT/oracle_probs.parquet" --quiet > /dev/null
row() {   # name, scores table
    "$PY" bench/eval_defects.py "$OUT/defects_labels.parquet" "$2" --tolerance 20 --markdown-row "$1" 2>/dev/null
}
{
    echo "Command: bench/run_defect_bench.sh; machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F)"
    echo "Scoring time (train 6000 steps + predict + dedup): default $(cat "$OUT/defects_time.txt") s, camera only $(cat "$OUT/camera_only_time.txt") s"
    echo
    echo "| scores | defect share | recall pause | recall back-and-forth | recall retry | recall slow | recall all defects | precision | precision within 20 frames | removed |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
    row "default pipeline (built-in model trained on the data: camera + robot state)" "$OUT/defects_scores.parquet"
    row "camera only (--progress-state none)" "$OUT/camera_only_scores.parquet"
    row "perfect progress model (upper bound)" "$OUT/oracle_scores.parquet"
} | tee "$OUT/defects_results.md"
