#!/usr/bin/env python3
"""Writes the robomimic-layout HDF5 input of the LeRobot benchmark (bench/run_lerobot_bench.sh).

The layout, the trajectories and every dataset come from testdata/generate_robomimic.py (the
robomimic variant, /data env_args with control_freq 20, demo_i/{actions (T,7) float64,
obs/agentview_image and obs/robot0_eye_in_hand_image (T,84,84,3) uint8, obs/robot0_eef_pos,
robot0_eef_quat, robot0_gripper_qpos, object, rewards, dones, states (T,32)}, num_samples, /mask);
only the camera frames differ: on top of its render (anti-aliased cube and gripper, exposure flicker,
+-1 grey level of sensor noise) a soft light band sweeps across each camera, so every pixel changes a
little from frame to frame and a video encoder sees motion everywhere, as with a real camera, instead
of the static background of the test fixtures. next_obs is left out (a LeRobot writer ignores it).

    target/venv/bin/python bench/make_lerobot_bench_data.py OUT.hdf5 [--demos 20] [--steps 150]

prints {"out", "demos", "steps", "frames", "bytes", "seconds"} as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testdata"))
import generate_robomimic as gr  # noqa: E402  (the shared robomimic layout)

SWEEP_PERIOD = 90.0  # frames for the light band to cross a camera once
SWEEP_AMPLITUDE = 28.0  # grey levels

_render = gr.render_camera


def render_moving(rng: np.random.Generator, traj, size: int, camera_idx: int, wrist: bool, noise: int = 1) -> np.ndarray:
    """generate_robomimic's frames plus a moving light band (a smooth gradient drifting over time)."""
    frames = _render(rng, traj, size, camera_idx, wrist, noise).astype(np.float32)
    n = len(frames)
    yy, xx = np.meshgrid(np.linspace(0, 1, size, dtype=np.float32), np.linspace(0, 1, size, dtype=np.float32),
                         indexing="ij")
    phase = 2 * np.pi * (np.arange(n, dtype=np.float32) / SWEEP_PERIOD + 0.37 * camera_idx)
    band = np.sin(2 * np.pi * (0.8 * xx + 0.5 * yy)[None] - phase[:, None, None])
    tint = np.array([1.0, 0.85, 0.7], np.float32)
    frames += SWEEP_AMPLITUDE * band[..., None] * tint
    return np.clip(frames, 0, 255).astype(np.uint8)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", help="output .hdf5 (overwritten)")
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--steps", type=int, default=150, help="frames per demo (all demos the same length)")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--image-noise", type=int, default=1, help="sensor noise in grey levels")
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    gr.render_camera = render_moving  # generate() looks it up at call time
    t0 = time.monotonic()
    gen_args = gr.parse_args([
        "--out", args.out, "--demos", str(args.demos), "--min-len", str(args.steps), "--max-len", str(args.steps),
        "--seed", str(args.seed), "--image-size", str(args.image_size), "--image-noise", str(args.image_noise),
        "--cameras", "agentview,robot0_eye_in_hand", "--compress", "gzip", "--no-next-obs",
    ])
    demos, steps = gr.generate(gen_args)
    print(json.dumps({"out": args.out, "demos": demos, "steps": args.steps, "frames": steps,
                      "bytes": os.path.getsize(args.out), "seconds": round(time.monotonic() - t0, 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
