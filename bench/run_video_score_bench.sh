#!/usr/bin/env bash
# Scoring cost per frame: a LeRobot v3.0 dataset with an AV1 camera against the same frames
# stored as pixels in robomimic HDF5, beside one PyAV decode pass of its videos, in one run.
# The data: the episodes of ../shared/fixtures/lerobot/v21_g1 that are present (3 episodes,
# 1,093 frames, 480 x 640 AV1), converted to v3.0, and that converted to robomimic.
# Scoring is `score --train-steps STEPS --progress-state none` (the two datasets name their
# state differently; the camera alone makes them the same task), so the fixed cost of training
# stays small and what is left is per frame: reading, resizing, predicting, dedup.
# Results: bench/out/video_score_results.md.
source "$(dirname "$0")/prologue.sh"
OUT=bench/out/video_score
STEPS=${STEPS:-1}
mkdir -p "$OUT"
[ -d "$OUT/g1_v30" ] || "$BIN" convert ../shared/fixtures/lerobot/v21_g1 "$OUT/g1_v30" --skip-corrupt --quiet 2> /dev/null
[ -f "$OUT/g1.hdf5" ] || "$BIN" convert "$OUT/g1_v30" "$OUT/g1.hdf5" --quiet
measure() {   # id, label, dataset
    /usr/bin/time -f "%e %U %M" -o "$OUT/$1.time" "$BIN" score "$3" --out "$OUT/$1_scores.parquet" --force --quiet \
        --train-steps "$STEPS" --progress-state none > /dev/null
    read -r wall user rss < "$OUT/$1.time"
    frames=$("$BIN" info "$3" --json | "$PY" -c 'import json,sys; print(json.load(sys.stdin)["steps"])')
    echo "| $2 | $frames | $wall | $user | $(( rss / 1024 )) | $("$PY" -c "print(f'{1000 * $wall / $frames:.2f}')") |"
}
decode=$("$PY" bench/video_decode_pass.py "$OUT"/g1_v30/videos/*/*/*.mp4)
dframes=$(echo "$decode" | "$PY" -c 'import json,sys; print(json.load(sys.stdin)["frames"])')
dsecs=$(echo "$decode" | "$PY" -c 'import json,sys; print(json.load(sys.stdin)["seconds"])')
{
    echo "Command: bench/run_video_score_bench.sh (STEPS=$STEPS); machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
    echo
    echo "| run | frames | wall s | user s | peak RSS MB | wall ms per frame |"
    echo "|---|---|---|---|---|---|"
    measure hdf5 "robomimic HDF5 (pixels)" "$OUT/g1.hdf5"
    measure video "LeRobot v3.0 (AV1 video)" "$OUT/g1_v30"
    echo "| one PyAV decode pass to RGB (threads auto) | $dframes | $dsecs | - | - | $("$PY" -c "print(f'{1000 * $dsecs / $dframes:.2f}')") |"
} | tee "$OUT/../video_score_results.md"
