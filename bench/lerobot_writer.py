#!/usr/bin/env python3
"""The lerobot side of the LeRobot benchmark (bench/run_lerobot_bench.sh): robomimic HDF5 -> LeRobot
v3.0 with lerobot's own writer, and every frame read back with lerobot's own loader.

Runs in the lerobot venv (target/venv-lerobot, made by scripts/check-lerobot.sh; lerobot 0.4.4 and
h5py).

  write IN.hdf5 OUT_ROOT [--vcodec libsvtav1] [--image-writer-threads 0] [--streaming-encoding]
      What a user converting a robomimic file with lerobot writes (the pattern of lerobot's port
      examples): LeRobotDataset.create(repo_id, fps, features, root, use_videos=True, vcodec=...),
      then per demo (numeric order) one add_frame per step and save_episode, then finalize().
      fps = env_args env_kwargs control_freq (20 in robosuite). Features:
        observation.images.<camera>  video (H, W, 3) for every obs/<camera>_image (uint8, 4-D)
        observation.state            float32 (9): robot0_eef_pos, robot0_eef_quat, robot0_gripper_qpos
        action                       float32 (7): actions
        next.reward                  float32 (1): rewards
        next.done                    bool (1): dones
      task: the demo's ep_meta "lang", else env_args env_name. Encoder settings are lerobot's
      defaults (libsvtav1, yuv420p, g=2, crf=30); lerobot writes each frame as a PNG, then encodes
      each episode's PNGs (or, with --streaming-encoding, feeds the encoder while recording).
      Prints {"mode", "seconds" (HDF5 open to finalize), "episodes", "frames", "bytes", "vcodec"}.

  read ROOT [--video-backend pyav] [--num-workers 0]
      LeRobotDataset(repo_id, root=ROOT, video_backend=...) and dataset[i] for every i (every
      camera frame decoded), or with --num-workers N a torch DataLoader (batch 32) over it.
      Prints {"mode", "seconds" (constructor to last item), "frames", "episodes", "frames_per_s",
      "camera_frames_per_s", "video_backend"}.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO_ID = "local/lerobot_bench"
STATE_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


def demo_order(names: list[str]) -> list[str]:
    return sorted(names, key=lambda n: int(n.rsplit("_", 1)[1]) if n.rsplit("_", 1)[-1].isdigit() else 1 << 30)


def cmd_write(args: argparse.Namespace) -> dict:
    import h5py
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    t0 = time.monotonic()
    f = h5py.File(args.input, "r")
    data = f["data"]
    env_args = json.loads(data.attrs["env_args"])
    fps = int(env_args.get("env_kwargs", {}).get("control_freq", 20))
    names = demo_order(list(data.keys()))
    first = data[names[0]]
    cameras = [k for k in first["obs"] if k.endswith("_image") and first["obs"][k].ndim == 4]
    features: dict = {}
    for cam in cameras:
        h, w, c = first["obs"][cam].shape[1:]
        features[f"observation.images.{cam[:-len('_image')]}"] = {
            "dtype": "video", "shape": (h, w, c), "names": ["height", "width", "channels"]}
    state_keys = [k for k in STATE_KEYS if k in first["obs"]]
    state_names = [f"{k}_{i}" for k in state_keys for i in range(first["obs"][k].shape[1])]
    features["observation.state"] = {"dtype": "float32", "shape": (len(state_names),), "names": state_names}
    features["action"] = {"dtype": "float32", "shape": (first["actions"].shape[1],), "names": None}
    features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    features["next.done"] = {"dtype": "bool", "shape": (1,), "names": None}

    dataset = LeRobotDataset.create(
        repo_id=REPO_ID, fps=fps, features=features, root=args.out, robot_type="Panda", use_videos=True,
        vcodec=args.vcodec, image_writer_threads=args.image_writer_threads,
        streaming_encoding=args.streaming_encoding,
    )
    frames = 0
    for name in names:
        demo = data[name]
        ep_meta = json.loads(demo.attrs["ep_meta"]) if "ep_meta" in demo.attrs else {}
        task = ep_meta.get("lang") or env_args.get("env_name") or "robomimic task"
        images = {cam: demo["obs"][cam][()] for cam in cameras}
        state = np.concatenate([demo["obs"][k][()] for k in state_keys], axis=1).astype(np.float32)
        actions = demo["actions"][()].astype(np.float32)
        rewards = demo["rewards"][()].astype(np.float32)
        dones = demo["dones"][()].astype(bool)
        for t in range(len(actions)):
            frame = {f"observation.images.{cam[:-len('_image')]}": images[cam][t] for cam in cameras}
            frame.update({
                "observation.state": state[t],
                "action": actions[t],
                "next.reward": rewards[t:t + 1],
                "next.done": dones[t:t + 1],
                "task": task,
            })
            dataset.add_frame(frame)
        dataset.save_episode()
        frames += len(actions)
    dataset.finalize()
    f.close()
    seconds = time.monotonic() - t0
    size = sum(p.stat().st_size for p in Path(args.out).rglob("*") if p.is_file())
    return {"mode": "write", "seconds": round(seconds, 3), "episodes": len(names), "frames": frames,
            "bytes": size, "vcodec": args.vcodec, "cameras": len(cameras),
            "streaming_encoding": args.streaming_encoding, "image_writer_threads": args.image_writer_threads}


def cmd_read(args: argparse.Namespace) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    t0 = time.monotonic()
    dataset = LeRobotDataset(REPO_ID, root=args.root, video_backend=args.video_backend)
    n = len(dataset)
    cams = len(dataset.meta.video_keys)
    count = 0
    if args.num_workers:
        import torch

        loader = torch.utils.data.DataLoader(dataset, batch_size=32, num_workers=args.num_workers, shuffle=False)
        for batch in loader:
            count += len(batch["index"])
    else:
        for i in range(n):
            item = dataset[i]
            for key in dataset.meta.video_keys:
                assert item[key].ndim == 3, (key, item[key].shape)
            count += 1
    seconds = time.monotonic() - t0
    if count != n:
        raise RuntimeError(f"read {count} items of {n}")
    return {"mode": "read", "seconds": round(seconds, 3), "frames": n, "episodes": dataset.meta.total_episodes,
            "frames_per_s": round(n / seconds, 1), "camera_frames_per_s": round(n * cams / seconds, 1),
            "video_backend": args.video_backend, "num_workers": args.num_workers}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("write", help="robomimic HDF5 -> LeRobot v3.0 with lerobot's writer")
    p.add_argument("input")
    p.add_argument("out", help="dataset root to create (must not exist)")
    p.add_argument("--vcodec", default="libsvtav1", help="lerobot's default libsvtav1; or h264, hevc, ...")
    p.add_argument("--image-writer-threads", type=int, default=0, help="lerobot's AsyncImageWriter threads (0: inline)")
    p.add_argument("--streaming-encoding", action="store_true", help="encode while recording instead of via PNGs")
    p.set_defaults(run=cmd_write)
    p = sub.add_parser("read", help="every item through lerobot's loader")
    p.add_argument("root")
    p.add_argument("--video-backend", default="pyav", choices=["pyav", "torchcodec"])
    p.add_argument("--num-workers", type=int, default=0, help="0: dataset[i] in a loop; N: torch DataLoader")
    p.set_defaults(run=cmd_read)
    args = parser.parse_args()
    logging.getLogger().setLevel(logging.WARNING)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    print(json.dumps(args.run(args)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
