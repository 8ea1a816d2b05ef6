#!/usr/bin/env bash
# Creates (or reuses) a venv for the policy benchmark and prints its python.
#   bench/policy/venv.sh full   target/venv-policy from requirements.txt (torch included; run.sh)
#   bench/policy/venv.sh sim    target/venv-sim from requirements-sim.txt (the suite's smoke test)
# A venv is rebuilt when its requirements file changed since it was made.
set -euo pipefail
cd "$(dirname "$0")/../.."
case "${1:-full}" in
    full) VENV=target/venv-policy; REQ=bench/policy/requirements.txt ;;
    sim) VENV=target/venv-sim; REQ=bench/policy/requirements-sim.txt ;;
    *) echo "usage: bench/policy/venv.sh full|sim" >&2; exit 2 ;;
esac
stamp="$(cat bench/policy/requirements-sim.txt "$REQ" | sha256sum | cut -c1-16)"
if [ "$(cat "$VENV/.scizor-requirements" 2>/dev/null)" != "$stamp" ]; then
    command -v python3 >/dev/null || { echo "error: python3 is needed for the policy benchmark" >&2; exit 1; }
    python3 -m venv "$VENV" >&2
    "$VENV/bin/pip" install -q --disable-pip-version-check -r "$REQ" >&2
    echo "$stamp" > "$VENV/.scizor-requirements"
fi
echo "$VENV/bin/python"
