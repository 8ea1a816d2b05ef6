#!/usr/bin/env bash
# Does curation help a trained policy? The whole benchmark, from a clean clone:
#   bench/policy/run.sh            2 tasks x 5 arms x 3 seeds x 50 rollouts (111 min on 2 cores from a
#                                  clean clone, 20 of them the build and the venv; docs/benchmarks.md)
# Settings (environment): TASKS ("Lift Stack"), DEMOS (100), SEEDS (3), ROLLOUTS (50), STEPS (20000
# BC steps), JOBS (parallel runs; the machine's cores), TRAINER (auto: torch, else numpy),
# POLICY_OUT (bench/out/policy), DOC (docs/benchmarks.md; "none" leaves the doc alone),
# PRUNE_ARGS (extra options for the arm that trains the progress model).
# Demos and arms are made once per task and kept (delete POLICY_OUT to regenerate them, or set
# REBUILD_ARMS=1 to prune again, say with a new build); training and rollouts are redone
# every time. Writes POLICY_OUT/results.md, success.svg and the section in the doc.
set -euo pipefail
cd "$(dirname "$0")/../.."
TASKS=${TASKS:-"Lift Stack"}
DEMOS=${DEMOS:-100}
SEEDS=${SEEDS:-3}
ROLLOUTS=${ROLLOUTS:-50}
STEPS=${STEPS:-20000}
CORES=$(nproc)  # before OMP_NUM_THREADS is set below: nproc honours it
JOBS=${JOBS:-$CORES}
TRAINER=${TRAINER:-auto}
ROOT=${POLICY_OUT:-bench/out/policy}
DOC=${DOC:-docs/benchmarks.md}
PRUNE_ARGS=${PRUNE_ARGS:-}
BIN=${SCIZOR_BIN:-target/release/scizor-convert}
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}

started=$(date +%s)
if [ "$TRAINER" = numpy ]; then PY=$(bench/policy/venv.sh sim); else PY=$(bench/policy/venv.sh full); fi
[ -n "${SCIZOR_BIN:-}" ] || cargo build --release --quiet
mkdir -p "$ROOT"
phase() { echo "[$(( $(date +%s) - started ))s] $*" >&2; }

for task in $TASKS; do
    dir="$ROOT/$task"
    mkdir -p "$dir/results"
    if [ ! -f "$dir/demos.hdf5" ]; then
        phase "$task: generating $DEMOS demos"
        "$PY" bench/policy/demos.py --task "$task" --demos "$DEMOS" --workers "$JOBS" \
            --out "$dir/demos.hdf5" --labels "$dir/labels.json" 2> "$dir/demos.log" > "$dir/demos.json"
    fi
    if [ ! -f "$dir/arms/arms.json" ] || [ -n "${REBUILD_ARMS:-}" ]; then
        phase "$task: building the arms"
        "$PY" bench/policy/arms.py --data "$dir/demos.hdf5" --labels "$dir/labels.json" --bin "$BIN" \
            --out "$dir/arms" --prune-args "$PRUNE_ARGS" > /dev/null
    fi
    cp "$dir/arms/arms.json" "$dir/arms.json"
    rm -f "$dir"/results/*.json
done

phase "training and rolling out $SEEDS seeds per arm"
for task in $TASKS; do
    for arm in all prune random oracle no_discount; do
        for seed in $(seq 0 $((SEEDS - 1))); do
            echo "$task $arm $seed"
        done
    done
done | xargs -P "$JOBS" -L 1 bash -c '
    task=$0 arm=$1 seed=$2 dir="'"$ROOT"'/$0"
    "'"$PY"'" bench/policy/train_eval.py --task "$task" --data "$dir/arms/$arm.hdf5" --seed "$seed" \
        --rollouts "'"$ROLLOUTS"'" --steps "'"$STEPS"'" --trainer "'"$TRAINER"'" \
        --out "$dir/results/${arm}_seed$seed.json" 2>> "$dir/results/${arm}_seed$seed.log" > /dev/null \
        || { echo "error: $task $arm seed $seed failed, see $dir/results/${arm}_seed$seed.log" >&2; exit 255; }'

elapsed=$(( $(date +%s) - started ))
header="Command: \`bench/policy/run.sh\` (TASKS=\"$TASKS\" DEMOS=$DEMOS SEEDS=$SEEDS ROLLOUTS=$ROLLOUTS STEPS=$STEPS); \
machine: $CORES cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F); \
total $((elapsed / 60)) min $((elapsed % 60)) s."
if [ "$DOC" = none ]; then
    "$PY" bench/policy/report.py --root "$ROOT" --header "$header"
else
    "$PY" bench/policy/report.py --root "$ROOT" --header "$header" --doc "$DOC"
fi
phase "done"
