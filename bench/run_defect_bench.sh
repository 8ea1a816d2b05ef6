#!/usr/bin/env bash
# Does the default curation pipeline remove injected defects? Generates the labelled defect
# benchmark (bench/generate_defects.py), scores it with the default pipeline (the built-in
# progress model trained on it, watching the camera and the robot state, built-in chunk
# embeddings, robomimic preset) once per model seed, with the camera alone, and with a perfect
# progress model (bench/oracle_probs.py) as the upper bound, then evaluates each
# (bench/eval_defects.py). Then the same on the data converted to LeRobot v3.0 with the camera
# as AV1 video (the pipeline decodes the video, so what it sees has been through the codec):
# the default pipeline and the perfect model.
#
#   PACE=common   (default) every steady demo moves at one pace, as one expert does; results in
#                 bench/out/common_pace/defects_results.md. The detection targets are measured here.
#   PACE=per-demo the earlier design: steady lengths drawn from 100..200 frames whatever the path,
#                 so steady demos differ in speed up to 2x and a two-frame progress model reads the
#                 slower ones as lagging (docs/benchmarks.md); results in bench/out/defects_results.md.
#   SEEDS="42 1 2" the default pipeline's model seeds (one row each).
#   DEMOS=60      demos generated (half of them defective); 120 doubles every defect count (20
#                 pauses instead of 10), for recall figures that one pause moves by 5% not 10%;
#                 results then in bench/out/common_120 (or per_demo_120).
source "$(dirname "$0")/prologue.sh"
PACE=${PACE:-common}
SEEDS=${SEEDS:-42 1 2}
DEMOS=${DEMOS:-60}
case "$PACE" in
    common) OUT=bench/out/common_pace ;;
    per-demo) OUT=bench/out ;;
    *) echo "PACE must be common or per-demo" >&2; exit 2 ;;
esac
if [ "$DEMOS" != 60 ]; then OUT=bench/out/${PACE//-/_}_$DEMOS; fi
mkdir -p "$OUT"
[ -f "$OUT/defects.hdf5" ] || "$PY" bench/generate_defects.py --pace "$PACE" --demos "$DEMOS" \
    --out "$OUT/defects.hdf5" --labels "$OUT/defects_labels.parquet"
for seed in $SEEDS; do
    rm -rf "$OUT/defects_scores_$seed.parquet" "$OUT/defects_model_$seed"
    /usr/bin/time -f "%e" -o "$OUT/defects_time_$seed.txt" "$BIN" score "$OUT/defects.hdf5" --out "$OUT/defects_scores_$seed.parquet" \
        --seed "$seed" --save-model "$OUT/defects_model_$seed" --quiet > /dev/null
done
# The camera alone, as the reference's model watches (no robot state).
first=${SEEDS%% *}
rm -rf "$OUT/camera_only_scores.parquet"
/usr/bin/time -f "%e" -o "$OUT/camera_only_time.txt" "$BIN" score "$OUT/defects.hdf5" --out "$OUT/camera_only_scores.parquet" \
    --seed "$first" --progress-state none --quiet > /dev/null
"$PY" bench/oracle_probs.py "$OUT/defects_labels.parquet" "$OUT/oracle_probs.parquet"
"$BIN" score "$OUT/defects.hdf5" --out "$OUT/oracle_scores.parquet" --probs "$OUT/oracle_probs.parquet" --force --quiet > /dev/null
# LeRobot v3.0 with AV1 video; its episodes are the demos in order, named 0, 1, ...
rm -rf "$OUT/defects_lerobot" "$OUT"/lerobot_scores_*.parquet "$OUT/lerobot_oracle_scores.parquet"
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
for seed in $SEEDS; do
    /usr/bin/time -f "%e" -o "$OUT/lerobot_time_$seed.txt" "$BIN" score "$OUT/defects_lerobot" \
        --out "$OUT/lerobot_scores_$seed.parquet" --seed "$seed" --quiet > /dev/null
done
"$PY" bench/oracle_probs.py "$OUT/defects_lerobot_labels.parquet" "$OUT/lerobot_oracle_probs.parquet"
"$BIN" score "$OUT/defects_lerobot" --out "$OUT/lerobot_oracle_scores.parquet" --probs "$OUT/lerobot_oracle_probs.parquet" --force --quiet > /dev/null
row() {   # name, scores table[, labels]
    "$PY" bench/eval_defects.py "${3:-$OUT/defects_labels.parquet}" "$2" --tolerance 20 --markdown-row "$1" 2>/dev/null
}
{
    echo "Command: PACE=$PACE DEMOS=$DEMOS SEEDS=\"$SEEDS\" bench/run_defect_bench.sh; machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F)"
    echo -n "Scoring time (train 6000 steps + predict + dedup), s:"
    for seed in $SEEDS; do echo -n " HDF5 seed $seed $(cat "$OUT/defects_time_$seed.txt"), video seed $seed $(cat "$OUT/lerobot_time_$seed.txt");"; done
    echo " camera only $(cat "$OUT/camera_only_time.txt")"
    echo
    echo "| scores | defect share | recall pause | recall back-and-forth | recall retry | recall slow | recall all defects | precision | precision within 20 frames | removed | precision ceiling | precision / ceiling | average precision | R-precision |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    for seed in $SEEDS; do
        row "HDF5: default pipeline, model seed $seed (camera + robot state)" "$OUT/defects_scores_$seed.parquet"
    done
    row "HDF5: camera only (--progress-state none), seed $first" "$OUT/camera_only_scores.parquet"
    row "HDF5: perfect progress model (upper bound)" "$OUT/oracle_scores.parquet"
    for seed in $SEEDS; do
        row "LeRobot v3.0, AV1 video: default pipeline, model seed $seed" "$OUT/lerobot_scores_$seed.parquet" "$OUT/defects_lerobot_labels.parquet"
    done
    row "LeRobot v3.0, AV1 video: perfect progress model" "$OUT/lerobot_oracle_scores.parquet" "$OUT/defects_lerobot_labels.parquet"
} | tee "$OUT/defects_results.md"
