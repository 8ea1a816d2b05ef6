"""A real local Ray cluster on 127.0.0.1, a sharded prune through scripts/scizor-ray, one Ray
worker killed while it runs a shard: the run still succeeds, Ray retried the task, and the
output equals the same pipeline run in one process. Prints one JSON line; exits 1 on failure.

Usage: python ray_kill.py BIN INPUT.hdf5 WORKDIR
"""
import json
import os
import secrets
import signal
import subprocess
import sys
import time

BIN, INPUT, WORK = sys.argv[1], sys.argv[2], sys.argv[3]
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
PY = sys.executable
PORT = "6391"  # outside Ray's default worker port range 10002-19999
# Ray 2.60 authenticates with a token: the cluster and every driver get this run's own
# (RAY_AUTH_TOKEN), so nothing depends on a ~/.ray/auth_token left on the machine by an earlier
# `ray start` (with RAY_AUTH_MODE=token and no token, `ray start` refuses to start).
ENV = dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token",
           RAY_AUTH_TOKEN=secrets.token_hex(32))
RAY = os.path.join(os.path.dirname(PY), "ray")
SCORING = ["--train-steps", "30", "--builtin-embeddings", "--subop-remove", "0.3"]


def run(cmd, **kw):
    done = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600, **kw)
    if done.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{done.stdout}\n{done.stderr}")
    return done.stdout


def single_process(out):
    """The same pipeline in one process: train, score, prune."""
    model = os.path.join(WORK, "single-model")
    run([BIN, "score", INPUT, "--train-only", "--save-model", model, "--train-steps", "30", "-q"])
    scores = os.path.join(WORK, "single-scores.parquet")
    run([BIN, "score", INPUT, "--model", model, "--builtin-embeddings", "--train-steps", "30", "--subop-remove", "0.3",
         "--out", scores, "-q"])
    run([BIN, "prune", INPUT, out, "--scores", scores, "--subop-remove", "0.3", "-q"])


def shard_children():
    """(pid, Ray worker pid) of every scizor-convert running a shard of the score map step. A
    command runs as a supervising process (whose parent is the worker) and its work process
    (whose parent is the supervisor): either one leads to the worker."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            args = [a.decode(errors="replace") for a in open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")]
            if not (args and args[0] == BIN and "--shard" in args and "score" in args):
                continue
            parent = parent_of(int(pid))
            if cmdline_of(parent).split("\0")[0] == BIN:
                parent = parent_of(parent)
            # Only ever a Ray worker ("ray::run_logged" while it runs the task) is killed.
            if parent <= 1 or not ("ray::" in cmdline_of(parent) or "default_worker" in cmdline_of(parent)):
                continue
        except (OSError, ValueError, IndexError):
            continue  # the process ended while it was being looked at
        found.append((int(pid), parent))
    return found


def cmdline_of(pid):
    return open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="replace")


def parent_of(pid):
    return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])


def main():
    os.makedirs(WORK, exist_ok=True)
    temp = os.path.join(WORK, "ray")
    run([RAY, "start", "--head", f"--port={PORT}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats"])
    try:
        target = os.path.join(WORK, "sharded.hdf5")
        launcher = subprocess.Popen(
            [PY, os.path.join(ROOT, "scripts", "scizor-ray"), "prune", INPUT, target, "--workers", "2", "--shards", "4",
             "--address", f"127.0.0.1:{PORT}", "--bin", BIN, "--json", "--keep-work"] + SCORING,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
        killed = None
        deadline = time.time() + 300
        # Bounded: poll every 2 ms for at most 300 s, kill one worker once (a shard's score step
        # lasts well under a second).
        while killed is None and launcher.poll() is None and time.time() < deadline:
            children = shard_children()
            if children:
                child, worker = children[0]
                os.kill(worker, signal.SIGKILL)
                killed = {"worker": worker, "child": child}
            time.sleep(0.002)
        out, err = launcher.communicate(timeout=600)
        if launcher.returncode != 0:
            raise SystemExit(f"scizor-ray failed ({launcher.returncode}):\n{err}")
        try:
            report = json.loads(out)
        except json.JSONDecodeError:
            raise SystemExit(f"scizor-ray printed no JSON:\n{out}\n{err}")
        if killed is None:
            raise SystemExit("no shard task was seen running, nothing was killed")
        expected = os.path.join(WORK, "single.hdf5")
        single_process(expected)
        # The settings attribute names each run's sidecar path; everything else must be equal.
        same = subprocess.run([PY, os.path.join(ROOT, "tests", "interop", "h5_same.py"), expected, target,
                               "--ignore-attribute", "scizor_settings"], capture_output=True, text=True)
        import pyarrow.parquet as pq

        a = pq.read_table(os.path.join(WORK, "single-scores.parquet"))
        b = pq.read_table(target + ".scizor-work/scores.parquet")
        sidecar_same = a.schema == b.schema and all(a.column(c).equals(b.column(c)) for c in a.schema.names)
        print(json.dumps({"killed": killed, "retries": report["retries"], "same": same.returncode == 0,
                          "sidecar_same": sidecar_same,
                          "difference": same.stdout.strip(), "episodes_out": report.get("episodes_out"),
                          "transitions_kept": report.get("transitions_kept")}))
        if same.returncode != 0 or not sidecar_same or report["retries"] < 1:
            sys.exit(1)
        # --resume: a lost shard output and the final output are all that runs again.
        os.remove(os.path.join(target + ".scizor-work", "parts", "part-00002"))
        os.remove(target)
        resumed = json.loads(subprocess.run(
            [PY, os.path.join(ROOT, "scripts", "scizor-ray"), "prune", INPUT, target, "--workers", "2", "--shards", "4",
             "--address", f"127.0.0.1:{PORT}", "--bin", BIN, "--json", "--resume"] + SCORING,
            capture_output=True, text=True, env=ENV, timeout=600, check=True).stdout)
        again = subprocess.run([PY, os.path.join(ROOT, "tests", "interop", "h5_same.py"), expected, target,
                                "--ignore-attribute", "scizor_settings"], capture_output=True, text=True)
        print(json.dumps({"resumed_steps": resumed["steps"], "resumed_same": again.returncode == 0}))
        ran = {name: s["ran"] for name, s in resumed["steps"].items()}
        if again.returncode != 0 or ran != {"train": 0, "score": 0, "reduce": 0, "prune": 1, "merge": 1}:
            sys.exit(1)
    finally:
        subprocess.run([RAY, "stop", "--force"], capture_output=True, env=ENV, timeout=120)


main()
