#!/usr/bin/env bash
# Runs every libFuzzer target (fuzz/fuzz_targets) for SECONDS each, two at a time per two cores,
# seeded from the real fixtures, and tabulates executions, coverage and crashes.
#   bench/fuzz.sh SECONDS [TARGET...]      e.g. bench/fuzz.sh 600
# Needs cargo-fuzz (installed here if missing) and libFuzzer's nightly-only flags, which the
# stable toolchain accepts with RUSTC_BOOTSTRAP=1. Seeds go to fuzz/corpus/TARGET (ignored by
# git; the fixtures are never copied into the project), logs and bench/out/fuzz-summary.md to
# bench/out. Exit 1 if a target crashed: the input is in fuzz/artifacts/TARGET, and it becomes a
# regression test in the format crate.
set -euo pipefail
SECONDS_EACH=${1:?usage: bench/fuzz.sh SECONDS [TARGET...]}
shift
cd "$(dirname "$0")/.."
ROOT=$PWD
FIXTURES=${SCIZOR_FIXTURES:-$ROOT/../shared/fixtures}
export RUSTC_BOOTSTRAP=1
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
PY=target/venv/bin/python
[ -x "$PY" ] || scripts/install-deps.sh >/dev/null

cd fuzz
cargo fuzz build -O
mapfile -t ALL < <(cargo fuzz list)
if [ $# -gt 0 ]; then TARGETS=("$@"); else TARGETS=("${ALL[@]}"); fi

# Seed corpora: the fixtures' own bytes, cut to what one input may hold (-max_len).
MAX_LEN=65536
seed() { # seed TARGET FILE [PREFIX_BYTE]
    local dir=corpus/$1 name
    mkdir -p "$dir"
    name=$(printf '%s' "$2" | sha1sum | cut -c1-16)
    if [ $# -ge 3 ]; then
        { printf "\\x$3"; head -c $((MAX_LEN - 1)) "$2"; } > "$dir/$name"
    else
        head -c "$MAX_LEN" "$2" > "$dir/$name"
    fi
}
while IFS= read -r -d '' f; do seed mcap_file "$f"; done < <(find "$FIXTURES/mcap" -name '*.mcap' -size -64k -print0)
while IFS= read -r -d '' f; do
    seed tfrecord_example "$f"
done < <(find "$FIXTURES/rlds" -name '*.tfrecord*' -print0)
while IFS= read -r -d '' f; do seed rlds_metadata "$f"; done < <(find "$FIXTURES/rlds" -name '*.json' -print0)
while IFS= read -r -d '' f; do
    case "$(basename "$f")" in
        info.json) seed lerobot_metadata "$f" 00 ;;
        episodes.jsonl) seed lerobot_metadata "$f" 01 ;;
        tasks.jsonl) seed lerobot_metadata "$f" 02 ;;
        episodes_stats.jsonl) seed lerobot_metadata "$f" 03 ;;
    esac
done < <(find "$FIXTURES/lerobot" -path '*/meta/*' -print0)
# Schemas and CDR payloads as the fixtures' recordings carry them, read with the mcap library.
"$ROOT/$PY" - "$FIXTURES/mcap" corpus <<'EOF'
import hashlib, os, sys
from pathlib import Path
from mcap.reader import make_reader
src, out = Path(sys.argv[1]), Path(sys.argv[2])
for d in ("ros2msg_schema", "cdr_decode"):
    (out / d).mkdir(parents=True, exist_ok=True)
def put(d, data):
    (out / d / hashlib.sha1(data).hexdigest()[:16]).write_bytes(data[:65536])
for path in sorted(src.rglob("*.mcap")):
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            for schema in reader.get_summary().schemas.values():
                if schema.encoding == "ros2msg":
                    put("ros2msg_schema", schema.data)
            for n, (schema, channel, message) in enumerate(reader.iter_messages()):
                if n >= 40:
                    break
                if channel.message_encoding == "cdr":
                    for pick in range(3):
                        put("cdr_decode", bytes([pick]) + message.data)
    except Exception as e:  # a fixture without a summary: its schemas come from the others
        print(f"seeds: {path.name}: {e}", file=sys.stderr)
EOF
# env_args as robomimic files store it (the project's own generated files).
"$ROOT/$PY" - "$ROOT/testdata" corpus/robomimic_attributes <<'EOF'
import hashlib, sys
from pathlib import Path
import h5py
out = Path(sys.argv[2]); out.mkdir(parents=True, exist_ok=True)
for path in sorted(Path(sys.argv[1]).glob("*.hdf5")):
    with h5py.File(path, "r") as f:
        for text in [f["data"].attrs.get("env_args", "")] + list(f["data"].keys())[:5]:
            data = text.encode() if isinstance(text, str) else bytes(text)
            (out / hashlib.sha1(data).hexdigest()[:16]).write_bytes(data)
EOF

mkdir -p "$ROOT/bench/out"
run_one() {
    local t=$1 log=$ROOT/bench/out/fuzz-$1.log
    mkdir -p "corpus/$t" "artifacts/$t"
    # -close_fd_mask=3: the targets' own stdout and stderr are not the fuzzer's report.
    cargo fuzz run -O "$t" "corpus/$t" -- -max_total_time="$SECONDS_EACH" -max_len=$MAX_LEN \
        -print_final_stats=1 -close_fd_mask=3 -timeout=10 -rss_limit_mb=4096 > "$log" 2>&1 || true
}
export -f run_one
export SECONDS_EACH MAX_LEN ROOT
printf '%s\n' "${TARGETS[@]}" | xargs -P "$(nproc)" -I{} bash -c 'run_one {}'

SUMMARY=$ROOT/bench/out/fuzz-summary.md
{
    echo "fuzzing: ${SECONDS_EACH} s per target, $(nproc) cores, $(date -u +%F), $(rustc --version)"
    echo
    echo "| target | executions | exec/s | coverage (edges) | features | corpus | crashes |"
    echo "|---|---:|---:|---:|---:|---:|---:|"
    for t in "${TARGETS[@]}"; do
        log=$ROOT/bench/out/fuzz-$t.log
        execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
        rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
        last=$(grep -E '^#[0-9]+' "$log" | tail -1)
        cov=$(echo "$last" | grep -o 'cov: [0-9]*' | grep -o '[0-9]*' || echo "?")
        ft=$(echo "$last" | grep -o 'ft: [0-9]*' | grep -o '[0-9]*' || echo "?")
        corp=$(echo "$last" | grep -o 'corp: [0-9]*' | grep -o '[0-9]*' || echo "?")
        crashes=$(find "artifacts/$t" -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' \) | wc -l)
        echo "| $t | $execs | $rate | $cov | $ft | $corp | $crashes |"
    done
} > "$SUMMARY"
cat "$SUMMARY"
if find artifacts -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' \) | grep -q .; then
    echo "crashes found: fuzz/artifacts (reproduce with: cargo fuzz run -O TARGET FILE)" >&2
    exit 1
fi
