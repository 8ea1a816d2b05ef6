#!/usr/bin/env bash
# Does the default curation pipeline remove injected defects? Generates the labelled defect
# benchmark (bench/generate_defects.py), scores it with the default pipeline (the built-in
# progress model trained on it, watching the camera and the robot state, built-in chunk
# embeddings, robomimic preset), with the camera alone, and with a perfect progress model
# (bench/oracle_probs.py) as the upper bound, then evaluates each (bench/eval_defects.py).
# Then the same on the data converted to LeRobot v3.0 with the camera as AV1 video (the
# pipeline decodes the video, so what it sees has been through the codec): the default
# pipeline and the perfect model. Results: bench/out/defects_results.md.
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
# LeRobot v3.0 with AV1 video; its episodes are the demos in order, named 0, 1, ...
rm -rf "$OUT/defects_lerobot" "$OUT/lerobot_scores.parquet" "$OUT/lerobot_oracle_scores.parquet"
"$BIN" convert "$OUT/defects.hdf5" "$OUT/defects_lerobot" --to lerobot --quiet
"$PY" - "$OUT/defects_labels.parquet" "$OUT/defects_lerobot_labels.parquet" <<'RELABEL'
import json, sys, pyarrow as pa, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
order = {e: str(i) for i, e in enumerate(dict.fromkeys(t.column("episode").to_pylist()))}
names = pa.array([order[e] for e in t.column("episode").to_pylist()])
meta = json.loads(t.schema.metadata[b"scizor.bench"])
meta["nominal_length"] = {order[e]: v for e, v in meta["nominal_length"].items()}
t = t.set_column(t.schema.get_field_index("episode"), "episode", names)
pq.write_table(t.replace_schema_metadata({b"scizor.bench": json.dumps(meta).encode()}), sys.argv[2])
RELABEL
/usr/bin/time -f "%e" -o "$OUT/lerobot_time.txt" "$BIN" score "$OUT/defects_lerobot" --out "$OUT/lerobot_scores.parquet" --quiet > /dev/null
"$PY" bench/oracle_probs.py "$OUT/defects_lerobot_labels.parquet" "$OUT/lerobot_oracle_probs.parquet"
"$BIN" score "$OUT/defects_lerobot" --out "$OUT/lerobot_oracle_scores.parquet" --probs "$OUT/lerobot_oracle_probs.parquet" --quiet > /dev/null
row() {   # name, scores table[, labels]
    "$PY" bench/eval_defects.py "${3:-$OUT/defects_labels.parquet}" "$2" --tolerance 20 --markdown-row "$1" 2>/dev/null
}
{
    echo "Command: bench/run_defect_bench.sh; machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F)"
    echo "Scoring time (train 6000 steps + predict + dedup): default $(cat "$OUT/defects_time.txt") s, camera only $(cat "$OUT/camera_only_time.txt") s, LeRobot video $(cat "$OUT/lerobot_time.txt") s"
    echo
    echo "| scores | defect share | recall pause | recall back-and-forth | recall retry | recall slow | recall all defects | precision | precision within 20 frames | removed | precision ceiling | precision / ceiling | average precision | R-precision |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    row "default pipeline (built-in model trained on the data: camera + robot state)" "$OUT/defects_scores.parquet"
    row "camera only (--progress-state none)" "$OUT/camera_only_scores.parquet"
    row "perfect progress model (upper bound)" "$OUT/oracle_scores.parquet"
    row "LeRobot v3.0, AV1 video: default pipeline" "$OUT/lerobot_scores.parquet" "$OUT/defects_lerobot_labels.parquet"
    row "LeRobot v3.0, AV1 video: perfect progress model" "$OUT/lerobot_oracle_scores.parquet" "$OUT/defects_lerobot_labels.parquet"
} | tee "$OUT/defects_results.md"
