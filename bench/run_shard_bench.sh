#!/usr/bin/env bash
# Sharding: one score + prune run in one process against the same run as 4 shards + reduce +
# merge (the processes one after another, their CPU time summed) and on a local Ray with 4
# workers (wall time, Ray's start-up included), same data, same machine, one run. Then the
# memory of the reduce step at the bench size and at 10x. Results: bench/out/shard_results.md.
#
# Data: 150 rendered demos (bench/generate_defects.py) merged with themselves 7 times (1050
# demos, 190k frames: the single run takes > 3 min here); the 10x reduce reads the partial
# results of that dataset merged 10 times, made from the bench's own partial results
# (bench/replicate_partials.py: the map step computes every episode from itself alone).
#
# Usage: bench/run_shard_bench.sh [COPIES]   (default 7)
source "$(dirname "$0")/prologue.sh"
OUT=bench/out/shard
mkdir -p "$OUT"
COPIES=${1:-7}
BASE=$OUT/demos-150.hdf5
[ -f "$BASE" ] || "$PY" bench/generate_defects.py --demos 150 --out "$BASE" --labels "$OUT/labels-150.parquet"
BIN=$PWD/$BIN
DATA=$OUT/demos-x$COPIES.hdf5
[ -f "$DATA" ] || "$BIN" merge $(for _ in $(seq "$COPIES"); do echo "$BASE"; done) --out "$DATA" -q
SCORING=(--builtin-embeddings --train-steps 2000)
LOG=$OUT/times.txt
: > "$LOG"

# One line per process: step, wall s, user s, sys s, max RSS KB.
timed() {   # name, command...
    local name=$1
    shift
    /usr/bin/time -f "$name %e %U %S %M" -a -o "$LOG" "$@" > /dev/null
}
rm -rf "$OUT"/single* "$OUT"/sharded* "$OUT"/ray* "$OUT"/model "$OUT"/parts "$OUT"/partials "$OUT"/x10-*
timed train "$BIN" score "$DATA" --train-only --save-model "$OUT/model" --train-episodes 150 "${SCORING[@]}" -q

# Single process: score (with the model trained once, above), then prune.
timed single-score "$BIN" score "$DATA" --model "$OUT/model" "${SCORING[@]}" --out "$OUT/single-scores.parquet" -q
timed single-prune "$BIN" prune "$DATA" "$OUT/single.hdf5" --scores "$OUT/single-scores.parquet" -q

# 4 shards, one after another: map, reduce, map, merge.
mkdir -p "$OUT/partials" "$OUT/parts"
for k in 0 1 2 3; do
    timed shard-score "$BIN" score "$DATA" --model "$OUT/model" "${SCORING[@]}" --shard "$k/4" \
        --out "$OUT/partials/part-$k.parquet" -q
done
timed reduce "$BIN" score "$DATA" --model "$OUT/model" "${SCORING[@]}" --reduce "$OUT/partials" \
    --out "$OUT/sharded-scores.parquet" -q
for k in 0 1 2 3; do
    timed shard-prune "$BIN" prune "$DATA" "$OUT/parts/part-$k.hdf5" --scores "$OUT/sharded-scores.parquet" \
        --shard "$k/4" -q
done
timed merge "$BIN" merge "$OUT"/parts/part-{0,1,2,3}.hdf5 --out "$OUT/sharded.hdf5" -q
same=$("$PY" tests/interop/h5_same.py "$OUT/single.hdf5" "$OUT/sharded.hdf5" --ignore-attribute scizor_settings \
    && echo equal || echo DIFFERENT)

# Ray, 4 workers, a local instance started and stopped by the launcher (start-up included).
export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 RAY_USAGE_STATS_ENABLED=0
timed ray "$PY" scripts/scizor-ray prune "$DATA" "$OUT/ray.hdf5" --workers 4 --bin "$BIN" --json \
    --model "$OUT/model" "${SCORING[@]}"
ray_same=$("$PY" tests/interop/h5_same.py "$OUT/single.hdf5" "$OUT/ray.hdf5" --ignore-attribute scizor_settings \
    && echo equal || echo DIFFERENT)

# The reduce step at 10x: the bench dataset merged 10 times, its shards' partial results
# replicated from the bench's.
BIG=$OUT/demos-x$((COPIES * 10)).hdf5
[ -f "$BIG" ] || "$BIN" merge $(for _ in $(seq 10); do echo "$DATA"; done) --out "$BIG" -q
rm -rf "$OUT/partials-x10"
"$PY" bench/replicate_partials.py "$OUT/partials" 10 4 "$OUT/partials-x10" > /dev/null
timed reduce-x10 "$BIN" score "$BIG" --model "$OUT/model" "${SCORING[@]}" --reduce "$OUT/partials-x10" \
    --out "$OUT/x10-scores.parquet" -q
timed reduce-x10-64mb "$BIN" score "$BIG" --model "$OUT/model" "${SCORING[@]}" --reduce "$OUT/partials-x10" \
    --out "$OUT/x10-scores-64mb.parquet" --dedup-memory-mb 64 -q
# k-means on a sample (64 chunks per centroid): a reduce-step setting the partial results record.
rm -rf "$OUT/partials-x10-64"
"$PY" bench/replicate_partials.py "$OUT/partials" 10 4 "$OUT/partials-x10-64" kmeans_points_per_centroid=64 > /dev/null
timed reduce-x10-sampled "$BIN" score "$BIG" --model "$OUT/model" "${SCORING[@]}" --kmeans-points-per-centroid 64 \
    --reduce "$OUT/partials-x10-64" --out "$OUT/x10-scores-sampled.parquet" --dedup-memory-mb 64 -q
ls -l "$OUT"/partials/*.parquet "$OUT"/partials-x10/*.parquet "$OUT"/single-scores.parquet "$OUT"/x10-scores.parquet \
    | awk '{print $5, $9}' > "$OUT/sizes.txt"

"$PY" - "$LOG" "$DATA" "$BIG" "$same" "$ray_same" <<'EOF' | tee bench/out/shard_results.md
import collections, os, platform, subprocess, sys, datetime
import pyarrow.parquet as pq
log, data, big, same, ray_same = sys.argv[1:6]
rows = collections.defaultdict(list)
for line in open(log):
    if len(line.split()) != 5:  # /usr/bin/time's note on a failed command
        continue
    name, wall, user, sys_, rss = line.split()
    rows[name].append((float(wall), float(user) + float(sys_), int(rss)))
def tot(*names):
    w = sum(r[0] for n in names for r in rows[n]); c = sum(r[1] for n in names for r in rows[n])
    m = max((r[2] for n in names for r in rows[n]), default=0)
    return w, c, m
cpu = subprocess.run(["sh", "-c", "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"], capture_output=True, text=True).stdout.strip()
print(f"Command: bench/run_shard_bench.sh; machine: {os.cpu_count()} cores, {cpu}; {datetime.date.today()}")
n_eps = len(set(pq.read_table(os.path.join(os.path.dirname(log), "single-scores.parquet"), columns=["episode"]).column(0).to_pylist()))
print(f"Data: {data} ({n_eps} demos, generate_defects.py), built-in model trained once ({tot('train')[0]:.0f} s, in both)")
print()
print("| run | wall s | CPU s (user+sys) | max RSS MB |")
print("|---|---|---|---|")
s = tot("single-score", "single-prune"); h = tot("shard-score", "reduce", "shard-prune", "merge"); r = tot("ray")
print(f"| single process: score + prune | {s[0]:.1f} | {s[1]:.1f} | {s[2]/1024:.0f} |")
print(f"| 4 shards + reduce + merge, one after another | {h[0]:.1f} | {h[1]:.1f} ({h[1]/s[1]:.2f}x) | {h[2]/1024:.0f} |")
print(f"| Ray, 4 workers, local start-up included | {r[0]:.1f} ({r[0]/s[0]:.2f}x) | (driver only) | |")
print()
print(f"Output against the single run's (h5_same.py, the settings attribute aside, which names each run's sidecar): 4 shards {same}, Ray {ray_same}.")
print()
print("| reduce step (score --reduce) | wall s | max RSS MB |")
print("|---|---|---|")
def chunks_of(path):
    t = pq.read_table(path, columns=["episode", "dedup_chunk"])
    return t.num_rows, len(set(zip(t.column(0).to_pylist(), t.column(1).to_pylist())))
base_rows, base_chunks = chunks_of(os.path.join(os.path.dirname(log), "single-scores.parquet"))
big_rows, big_chunks = chunks_of(os.path.join(os.path.dirname(log), "x10-scores.parquet"))
for name, label, (r_, c_) in [("reduce", "bench size", (base_rows, base_chunks)), ("reduce-x10", "10x, default limits", (big_rows, big_chunks)), ("reduce-x10-64mb", "10x, --dedup-memory-mb 64", (big_rows, big_chunks)), ("reduce-x10-sampled", "10x, --kmeans-points-per-centroid 64, 64 MB", (big_rows, big_chunks))]:
    if rows[name]:
        w, _, m = tot(name)
        print(f"| {label}: {r_} frames, {c_} chunks | {w:.1f} | {m/1024:.0f} |")
print()
print("Files (bytes): " + "; ".join(line.strip() for line in open(os.path.join(os.path.dirname(log), "sizes.txt"))))
EOF
