#!/usr/bin/env bash
# The heavy LeRobot client check (not run by CI): loads LeRobot v3.0 datasets with lerobot itself and
# reads every item, so that every frame of every camera is decoded by lerobot's own loader.
# tests/interop/check_lerobot.py is the light check CI runs (pyarrow + PyAV, no torch).
#
#   scripts/check-lerobot.sh ROOT [ROOT ...]   # prints one JSON line per dataset; exit 1 if any fails
#   scripts/check-lerobot.sh                   # only creates / verifies the venv and prints versions
#   LEROBOT_VIDEO_BACKEND=torchcodec scripts/check-lerobot.sh ROOT   # lerobot's other decoder
#
# The venv target/venv-lerobot (separate from target/venv: it pulls torch, about 8 GB with PyPI's
# CUDA wheels, under 1 GB with the CPU wheels) holds lerobot 0.4.4, the release that reads v3.0 only,
# and h5py (bench/lerobot_writer.py reads robomimic HDF5 with it). torch comes from the PyTorch CPU
# wheel index when that is reachable, else from PyPI. It is created when missing, then checked: the
# lerobot import, and PyAV (lerobot 0.4.4 pins av 15) encoding and decoding AV1 (libsvtav1 / libdav1d)
# and H.264, the codecs LeRobot datasets use. Each dataset is read as
# LeRobotDataset(repo_id="local/x", root=ROOT, video_backend="pyav") (torchvision's PyAV reader:
# seek to the keyframe before the timestamp, nearest frame within tolerance_s = 1e-4), then
# dataset[i] for every i; each item must hold every video key as a (C, H, W) frame.
# The Hugging Face hub is never contacted (HF_HUB_OFFLINE=1) and the Arrow cache that
# datasets.Dataset.from_parquet makes is a fresh temporary directory, removed afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=target/venv-lerobot
PINS=(lerobot==0.4.4 h5py==3.16.0)
TORCH_CPU_INDEX=https://download.pytorch.org/whl/cpu
BACKEND="${LEROBOT_VIDEO_BACKEND:-pyav}"

if ! "$VENV/bin/python" - "${PINS[@]}" 2>/dev/null <<'EOF'
import sys
from importlib.metadata import version
sys.exit(any(version(name) != want for name, want in (pin.split("==") for pin in sys.argv[1:])))
EOF
then
    python3 -m venv "$VENV"
    EXTRA=()
    if python3 -c "import urllib.request, sys; urllib.request.urlopen(sys.argv[1] + '/torch/', timeout=10)" \
        "$TORCH_CPU_INDEX" 2>/dev/null; then
        EXTRA=(--extra-index-url "$TORCH_CPU_INDEX")
        echo "installing ${PINS[*]} into $VENV (torch from the CPU wheel index)" >&2
    else
        echo "installing ${PINS[*]} into $VENV (CPU wheel index unreachable: torch from PyPI, ~8 GB)" >&2
    fi
    "$VENV/bin/pip" install -q --disable-pip-version-check "${EXTRA[@]}" "${PINS[@]}"
fi

# The venv works: lerobot imports, PyAV round-trips AV1 and H.264.
SVT_LOG=1 "$VENV/bin/python" - <<'EOF' >&2
import tempfile, os
from importlib.metadata import version
import av, numpy as np
import lerobot.datasets.lerobot_dataset  # noqa: F401
frames = [np.full((64, 64, 3), 16 * i, np.uint8) for i in range(6)]
with tempfile.TemporaryDirectory() as tmp:
    for encoder in ("libsvtav1", "libx264"):
        path = os.path.join(tmp, f"{encoder}.mp4")
        with av.open(path, "w") as out:
            stream = out.add_stream(encoder, rate=30)
            stream.width, stream.height, stream.pix_fmt = 64, 64, "yuv420p"
            for f in frames:
                out.mux(stream.encode(av.VideoFrame.from_ndarray(f, format="rgb24")))
            out.mux(stream.encode())
        with av.open(path) as inp:
            s = inp.streams.video[0]
            n = sum(1 for _ in inp.decode(s))
            assert n == len(frames), f"{encoder}: decoded {n} of {len(frames)} frames"
            codec = s.codec_context.codec.canonical_name
try:
    torchcodec = version("torchcodec")
except Exception:  # noqa: BLE001 - not installed on this platform
    torchcodec = "absent"
print(f"lerobot {version('lerobot')}, torch {version('torch')}, av {av.__version__}, torchcodec {torchcodec}: "
      "AV1 and H.264 encode and decode")
EOF

[ $# -eq 0 ] && exit 0

CACHE=$(mktemp -d)
trap 'rm -rf "$CACHE"' EXIT
status=0
for root in "$@"; do
    if ! HF_HUB_OFFLINE=1 HF_DATASETS_CACHE="$CACHE" HF_LEROBOT_HOME="$CACHE/lerobot" \
        "$VENV/bin/python" - "$root" "$BACKEND" <<'EOF'
import json, logging, sys, time, warnings
warnings.filterwarnings("ignore")  # torchvision's video API deprecation notice
logging.disable(logging.WARNING)
from lerobot.datasets.lerobot_dataset import LeRobotDataset

root, backend = sys.argv[1], sys.argv[2]
t0 = time.monotonic()
try:
    dataset = LeRobotDataset(repo_id="local/x", root=root, video_backend=backend)
    keys = dataset.meta.video_keys
    n = len(dataset)
    if n != dataset.meta.total_frames:
        raise RuntimeError(f"len(dataset) {n} != info.json total_frames {dataset.meta.total_frames}")
    for i in range(n):
        item = dataset[i]
        for key in keys:
            if item[key].ndim != 3:
                raise RuntimeError(f"item {i} {key}: shape {tuple(item[key].shape)}")
        if int(item["index"]) != i:
            raise RuntimeError(f"item {i} has index {int(item['index'])}")
except Exception as e:  # noqa: BLE001 - report any failure of lerobot as this dataset's
    print(json.dumps({"root": root, "ok": False, "error": f"{type(e).__name__}: {e}"}))
    sys.exit(1)
seconds = time.monotonic() - t0
print(json.dumps({"root": root, "ok": True, "frames": n, "episodes": dataset.meta.total_episodes,
                  "video_keys": len(keys), "camera_frames_decoded": n * len(keys),
                  "seconds": round(seconds, 2), "video_backend": backend}))
EOF
    then
        status=1
    fi
done
exit $status
