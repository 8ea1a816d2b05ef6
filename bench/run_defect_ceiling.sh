#!/usr/bin/env bash
# How far can SCIZOR's reference scoring go on localized defects, whatever the progress model?
# For several designs of the defect benchmark (bench/generate_defects.py: defect share, defect
# lengths), scores each with a perfect progress model (bench/oracle_probs.py through
# `score --probs`) at the default thresholds (robomimic preset: remove the top 29.3%), with the
# reference's discount (the default) and without it (`--no-discount`, the reference OXE
# scorer's switch). For the designs named in DEFAULT_ON it also runs the default pipeline (the
# built-in model trained on the data, once per seed in SEEDS) and scores that same model again
# with `--no-discount`, and with `--no-discount --alpha 0`. Results:
# bench/out/ceiling/results.md. About 1 min per design for the oracle and 2 more per training
# run, on 2 cores.
#
#   bench/run_defect_ceiling.sh                  # every design
#   DEFAULT_ON="" bench/run_defect_ceiling.sh    # the oracle only
source "$(dirname "$0")/prologue.sh"
OUT=bench/out/ceiling
DEFAULT_ON=${DEFAULT_ON-"issue matched"}
SEEDS=${SEEDS-"42 1"}
mkdir -p "$OUT"

# name | generator arguments | what the design asks
DESIGNS=(
  "issue||the benchmark of docs/benchmarks.md: half the demos with 1-2 defects, pauses 0.75-2 s"
  "dense|--defect-rate 1.0 --max-defects 3 --extra-defect-prob 0.8|every demo defective, up to 3 defects"
  "matched|--defect-rate 0.6 --pause-len 40,80 --slow-len 60,100|defect share near the preset's removal, pauses 2-4 s"
  "matched-long-back|--defect-rate 0.6 --pause-len 40,80 --back-len 25,45 --slow-len 60,100|as matched, back-and-forth 25-45 frames each way"
  "long|--defect-rate 1.0 --pause-len 40,100 --back-len 20,50 --slow-len 60,120|every demo defective, pauses 2-5 s"
  "very-long|--defect-rate 0.5 --pause-len 100,200 --back-len 40,80 --slow-len 100,200|pauses 5-10 s"
  "pauses-only|--defect-rate 0.6 --defect-types pause --max-defects 2 --extra-defect-prob 1.0 --pause-len 40,100|pauses of 2-5 s, nothing else"
)

row() {   # name, labels, scores
    "$PY" bench/eval_defects.py "$2" "$3" --tolerance 20 --markdown-row "$1" 2>/dev/null
}

rows=()
for design in "${DESIGNS[@]}"; do
    IFS='|' read -r name gen_args what <<< "$design"
    dir="$OUT/$name"
    mkdir -p "$dir"
    # shellcheck disable=SC2086  # the generator arguments are words
    "$PY" bench/generate_defects.py --out "$dir/defects.hdf5" --labels "$dir/labels.parquet" $gen_args > /dev/null
    "$PY" bench/oracle_probs.py "$dir/labels.parquet" "$dir/oracle_probs.parquet"
    rm -rf "$dir"/*scores*.parquet "$dir"/model_*
    "$BIN" score "$dir/defects.hdf5" --out "$dir/oracle_scores.parquet" --probs "$dir/oracle_probs.parquet" --quiet > /dev/null
    rows+=("$(row "$name: perfect progress model" "$dir/labels.parquet" "$dir/oracle_scores.parquet")")
    "$BIN" score "$dir/defects.hdf5" --out "$dir/oracle_nd_scores.parquet" --probs "$dir/oracle_probs.parquet" \
        --no-discount --quiet > /dev/null
    rows+=("$(row "$name: perfect progress model, --no-discount" "$dir/labels.parquet" "$dir/oracle_nd_scores.parquet")")
    if [[ " $DEFAULT_ON " == *" $name "* ]]; then
        for seed in $SEEDS; do
            "$BIN" score "$dir/defects.hdf5" --out "$dir/default_${seed}_scores.parquet" --seed "$seed" \
                --save-model "$dir/model_$seed" --quiet > /dev/null
            rows+=("$(row "$name: default pipeline, seed $seed" "$dir/labels.parquet" "$dir/default_${seed}_scores.parquet")")
            "$BIN" score "$dir/defects.hdf5" --out "$dir/default_${seed}_nd_scores.parquet" --model "$dir/model_$seed" \
                --no-discount --quiet > /dev/null
            rows+=("$(row "$name: the same model, --no-discount" "$dir/labels.parquet" "$dir/default_${seed}_nd_scores.parquet")")
            "$BIN" score "$dir/defects.hdf5" --out "$dir/default_${seed}_nd_a0_scores.parquet" --model "$dir/model_$seed" \
                --no-discount --alpha 0 --quiet > /dev/null
            rows+=("$(row "$name: the same model, --no-discount --alpha 0" "$dir/labels.parquet" "$dir/default_${seed}_nd_a0_scores.parquet")")
        done
    fi
    echo "$name: $what; generator arguments: ${gen_args:-(defaults)}" >> "$OUT/designs.txt.new"
done
mv "$OUT/designs.txt.new" "$OUT/designs.txt"
{
    echo "Command: bench/run_defect_ceiling.sh; machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F)"
    echo
    cat "$OUT/designs.txt"
    echo
    echo "| design: scores | defect share | recall pause | recall back-and-forth | recall retry | recall slow | recall all defects | precision | precision within 20 frames | removed | precision ceiling | precision / ceiling | average precision | R-precision |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    printf '%s\n' "${rows[@]}"
} | tee "$OUT/results.md"
