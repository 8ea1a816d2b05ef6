#!/usr/bin/env bash
# Spherical k-means + within-cluster max similarity (the state-action dedup engine,
# src/curation/dedup.rs) against faiss, side by side in one run: examples/kmeans_bench.rs and
# bench/kmeans_faiss.py on the same generated matrix with the same k, iteration cap and seed.
# Wall time and peak RSS come from /usr/bin/time; each contender runs REPEAT times, alternating,
# and the table shows the fastest run of each (the machine may be shared). Both stop before the
# cap once converged (ours when no assignment changes, faiss when the objective does not), so
# the table shows the iterations each ran. Results: bench/out/kmeans_results.md (copy them into
# docs/benchmarks.md).
#
#   bench/run_kmeans_bench.sh                      # 200,000 x 1024, k = 1000, 20 iterations
#   N=50000 K=500 ITERATIONS=5 REPEAT=1 bench/run_kmeans_bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=target/venv/bin/python
OUT=bench/out
CMDLINE=""
for v in N D CENTRES K ITERATIONS SEED REPEAT; do [ -n "${!v:-}" ] && CMDLINE+="$v=${!v} "; done
CMDLINE+="bench/run_kmeans_bench.sh"
N="${N:-200000}" D="${D:-1024}" CENTRES="${CENTRES:-3000}" K="${K:-1000}"
ITERATIONS="${ITERATIONS:-20}" SEED="${SEED:-1234}" REPEAT="${REPEAT:-3}"
command -v /usr/bin/time >/dev/null || { apt-get install -y -qq time >/dev/null; }
"$PY" -c "import faiss" 2>/dev/null || "$PY" -m pip install -q faiss-cpu
cargo build --release --quiet --example kmeans_bench
BIN=target/release/examples/kmeans_bench
mkdir -p "$OUT"
DATA="$OUT/kmeans_${N}x${D}.npy"
[ -f "$DATA" ] || "$PY" bench/kmeans_gen.py "$DATA" --n "$N" --d "$D" --centres "$CENTRES" --seed 0
cat "$DATA" > /dev/null   # every contender starts with the input in the page cache
rm -f "$OUT"/kmeans_run_*.json

measure() {   # id, command...: appends {"wall_s", "cpu_s", "peak_rss_mb", "load"} to the tool's JSON line
    local id=$1; shift
    local load; load=$(cut -d' ' -f1 /proc/loadavg)
    /usr/bin/time -f "%e %U %S %M" -o "$OUT/kmeans_time.txt" "$@" > "$OUT/kmeans_line.json"
    read -r wall user sys peak_kb < "$OUT/kmeans_time.txt"
    "$PY" - "$OUT/kmeans_line.json" "$wall" "$user" "$sys" "$peak_kb" "$load" >> "$OUT/kmeans_run_$id.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
wall, user, sys_, peak, load = map(float, sys.argv[2:])
r.update(wall_s=wall, cpu_s=round(user + sys_, 2), peak_rss_mb=round(peak / 1024), load=load)
print(json.dumps(r))
EOF
    echo "$id: $(tail -1 "$OUT/kmeans_run_$id.json")"
}

for r in $(seq "$REPEAT"); do
    measure scizor "$BIN" "$DATA" --k "$K" --iterations "$ITERATIONS" --seed "$SEED"
    measure faiss "$PY" bench/kmeans_faiss.py "$DATA" --k "$K" --iterations "$ITERATIONS" --seed "$SEED"
done

"$PY" - "$OUT" "$N" "$D" "$K" "$ITERATIONS" "$SEED" "$REPEAT" "$CENTRES" "$(date -u +%F)" "$CMDLINE" <<'EOF' | tee "$OUT/kmeans_results.md"
import json, os, sys
out, n, d, k, iterations, seed, repeat, centres, date, cmdline = sys.argv[1:]
def runs(id):
    p = os.path.join(out, f"kmeans_run_{id}.json")
    return [json.loads(l) for l in open(p)] if os.path.exists(p) else []
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
print(f"Input: {n} x {d} float32 unit vectors around {centres} centres (noise 0.8, 5% near-copies), bench/kmeans_gen.py")
print(f"k = {k}, iteration cap {iterations}, seed {seed}; fastest of {repeat} alternating runs per row")
print(f"Machine: {os.cpu_count()} cores, {cpu}, {mem:.0f} GB; {date}")
print(f"Command: {cmdline}")
print()
print("| run | Lloyd iterations | wall s | CPU s | k-means s | s / iteration | max-sim s | peak RSS MB | mean cos to centroid | max_sim > 0.99 |")
print("|---|---|---|---|---|---|---|---|---|---|")
rows = []
for id in ["scizor", "faiss"]:
    rs = runs(id)
    if not rs:
        continue
    best = min(rs, key=lambda r: r["wall_s"])
    if id == "scizor":
        label, detail = "scizor-convert (examples/kmeans_bench.rs)", f" ({best['seeding_s']:.1f} k-means++ seeding)"
    else:
        label, detail = f"{best['tool']} + numpy (bench/kmeans_faiss.py)", f" ({best['kmeans_s'] - best['train_s']:.1f} final search)"
    rows.append((id, best))
    print(f"| {label} | {best['iterations_run']} | {best['wall_s']:.1f} | {best['cpu_s']:.1f} | {best['kmeans_s']:.1f}{detail}"
          f" | {best['s_per_iteration']:.2f} | {best['maxsim_s']:.2f} | {best['peak_rss_mb']} | {best['objective']:.4f} | {best['max_sim_gt_0.99']} |")
print()
b = dict(rows)
if "scizor" in b and "faiss" in b:
    s, f = b["scizor"], b["faiss"]
    print(f"scizor-convert / faiss: wall {s['wall_s'] / f['wall_s']:.2f}, k-means {s['kmeans_s'] / f['kmeans_s']:.2f}, "
          f"per Lloyd iteration {s['s_per_iteration'] / f['s_per_iteration']:.2f}, max-sim {s['maxsim_s'] / f['maxsim_s']:.2f}.")
for id, best in rows:
    print(f"- {id}: load average before each run: " + ", ".join(f"{r['load']:.1f}" for r in runs(id)) + "; wall s: " + ", ".join(f"{r['wall_s']:.1f}" for r in runs(id)))
EOF
