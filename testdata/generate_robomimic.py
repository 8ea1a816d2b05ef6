#!/usr/bin/env python3
"""Generate synthetic robomimic-layout HDF5 files for scizor-convert's tests and benchmarks.

Why this exists: the real robomimic / LIBERO / MimicGen files are gigabytes and are not in git, but
the Rust reader/writer must be tested against files that h5py wrote *the way those projects' own
scripts write them* (h5py defaults, scalar variable-length UTF-8 string attributes, masks as
fixed-length byte strings, gzip level 4 with h5py's automatic chunking for observations).  The layout
follows /work/shared/reference/format-robomimic-hdf5.md; the in-file SCIZOR scores follow section 9
of scizor-method.md.

Everything is deterministic: every random stream is a numpy Generator seeded from
(--seed, demo number, purpose), so the same arguments give identical contents (byte-identical files
with gzip or no compression; h5py's LZF leaves its hash table uninitialised, so an LZF chunk's bytes,
never its decoded values, can differ between runs), and switching an option such as --with-scores
does not change the other datasets.

Sizes (measured on 2 CPU cores, h5py 3.16 / HDF5 2.0; 84x84 images, 2 cameras, next_obs on, the
default --image-noise 2, which gzips a frame to about 10.4 KB, ratio about 2x):
  --demos 100 --min-len 200 --max-len 300 --compress gzip   -> 1.08 GB (>= 1 GiB), 25776 steps, 76 s
  --demos 300 --min-len 200 --max-len 300 --compress gzip   -> 3.17 GB, 75975 steps, about 4 min
The size is roughly 2 (obs + next_obs) x cameras x total steps x 10.4 KB.  --image-noise 0 renders
clean, flat-shaded frames (about 0.6 KB a frame); the committed fixtures use it to stay small.

Examples:
  generate_robomimic.py --out /tmp/big.hdf5 --demos 100 --min-len 200 --max-len 300 --compress gzip
  testdata/regenerate.sh      (the committed fixtures; see testdata/README.md)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass

import h5py
import numpy as np

CONTROL_FREQ = 20  # Hz, robosuite's default control rate
CHUNK_TIME = 2.0  # seconds per SCIZOR dedup chunk
DEDUP_CHUNK = int(CHUNK_TIME * CONTROL_FREQ)  # C = 40 steps

# Purpose ids for the per-demo random streams: adding a stream never shifts the others.
STREAM_MOTION, STREAM_IMAGE, STREAM_SCORE, STREAM_MISC = 1, 2, 3, 4
STREAM_NAMES, STREAM_MASKS, STREAM_SIDECAR, STREAM_LENGTHS, STREAM_IDLE = 10, 11, 12, 13, 14
SIDECAR_SEED_OFFSET = 7919  # the sidecar uses another seed so tests can tell the two sources apart

MODEL_FILE_XML = (
    '<mujoco model="base">\n'
    '  <compiler angle="radian" meshdir="meshes/"/>\n'
    '  <option timestep="0.002"/>\n'
    '  <worldbody>\n'
    '    <body name="table" pos="0 0 0.8"><geom type="box" size="0.4 0.4 0.025"/></body>\n'
    '    <body name="cube_main" pos="0 0 0.83"><geom type="box" size="0.02 0.02 0.02"/></body>\n'
    '  </worldbody>\n'
    '</mujoco>\n'
)


def rng_for(seed: int, *keys: int) -> np.random.Generator:
    """One independent, reproducible stream per (seed, keys) so options cannot perturb each other."""
    return np.random.default_rng([seed, *keys])


# --------------------------------------------------------------------------------------------
# Synthetic trajectory
# --------------------------------------------------------------------------------------------


@dataclass
class Trajectory:
    """The per-step physical quantities every dataset of one demo is derived from."""

    actions: np.ndarray  # (N, 7) float64 in [-1, 1]
    eef_pos: np.ndarray  # (N, 3)
    eef_quat: np.ndarray  # (N, 4) x, y, z, w
    gripper_qpos: np.ndarray  # (N, 2)
    cube_pos: np.ndarray  # (N, 3)
    cube_quat: np.ndarray  # (N, 4)
    joints: np.ndarray  # (N, 9)
    pauses: list  # [(start, end)] stretches where the operator hesitates
    grasp_step: int


def smooth_signal(rng: np.random.Generator, n: int, dims: int, n_waves: int = 3) -> np.ndarray:
    """Sum of a few slow sinusoids per dimension: smooth like teleoperated motion, in about [-1, 1]."""
    t = np.arange(n, dtype=np.float64)[:, None]
    out = np.zeros((n, dims))
    for _ in range(n_waves):
        period = rng.uniform(30.0, 160.0, size=dims)
        phase = rng.uniform(0.0, 2 * np.pi, size=dims)
        amp = rng.uniform(0.2, 0.5, size=dims)
        out += amp * np.sin(2 * np.pi * t / period + phase)
    return out


def pick_pauses(rng: np.random.Generator, n: int) -> list:
    """One to three non-overlapping hesitation stretches; they become the high-subop-score runs."""
    pauses = []
    for _ in range(int(rng.integers(1, 4))):
        length = int(rng.integers(6, max(7, min(20, n // 5))))
        start = int(rng.integers(0, max(1, n - length)))
        if all(start >= e + 2 or start + length + 2 <= s for s, e in pauses):
            pauses.append((start, min(n, start + length)))
    return sorted(pauses)


def rotvec_to_quat_xyzw(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle to unit quaternions (x, y, z, w), the robosuite convention."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    axis = rotvec / np.maximum(angle, 1e-12)
    q = np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) to rotation matrices, for MimicGen's 4x4 poses."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def pose_matrix(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Homogeneous (N, 4, 4) poses, the MimicGen datagen_info representation."""
    out = np.zeros(pos.shape[:-1] + (4, 4))
    out[..., :3, :3] = quat_xyzw_to_matrix(quat)
    out[..., :3, 3] = pos
    out[..., 3, 3] = 1.0
    return out


def first_order_lag(target: np.ndarray, alpha: float) -> np.ndarray:
    """Exponential smoothing along time: fingers and joints lag their commands like real hardware."""
    out = np.empty_like(target)
    out[0] = target[0]
    for t in range(1, len(target)):
        out[t] = out[t - 1] + alpha * (target[t] - out[t - 1])
    return out


def make_trajectory(rng: np.random.Generator, n: int) -> Trajectory:
    """A Lift-like episode: reach, hesitate now and then, grasp, lift; actions are OSC_POSE deltas."""
    actions = np.zeros((n, 7))
    actions[:, :6] = np.clip(0.6 * smooth_signal(rng, n, 6), -0.95, 0.95)
    pauses = pick_pauses(rng, n)
    for s, e in pauses:
        actions[s:e, :6] = rng.normal(0.0, 0.003, size=(e - s, 6))
    grasp_step = int(rng.integers(int(0.35 * n), int(0.6 * n) + 1))
    actions[:, 6] = np.where(np.arange(n) >= grasp_step, 1.0, -1.0)  # -1 open, +1 closed
    actions = np.clip(actions, -1.0, 1.0)

    eef_pos = np.array([-0.1, 0.0, 1.0]) + rng.normal(0, 0.01, 3) + np.cumsum(actions[:, :3] * 0.004, axis=0)
    rotvec = np.array([np.pi - 0.03, 0.02, 0.01]) + np.cumsum(actions[:, 3:6] * 0.005, axis=0)
    eef_quat = rotvec_to_quat_xyzw(rotvec)
    finger_target = np.where(actions[:, 6:7] > 0, 0.0205, 0.04) * np.array([1.0, -1.0])
    gripper_qpos = first_order_lag(finger_target, 0.35)

    cube_rest = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.83])
    cube_pos = np.tile(cube_rest, (n, 1))
    attached = np.arange(n) >= grasp_step
    offset = eef_pos[grasp_step] - cube_rest
    cube_pos[attached] = eef_pos[attached] - offset
    cube_quat = np.tile(rotvec_to_quat_xyzw(np.array([0.0, 0.0, rng.uniform(-0.5, 0.5)])), (n, 1))
    cube_quat[attached] = rotvec_to_quat_xyzw(
        np.array([0.0, 0.0, 0.2]) + np.cumsum(actions[attached, 3:6] * 0.002, axis=0)
    )
    joints = first_order_lag(0.4 * smooth_signal(rng, n, 9, n_waves=2) + np.linspace(0, 1, 9), 0.5)
    return Trajectory(actions, eef_pos, eef_quat, gripper_qpos, cube_pos, cube_quat, joints, pauses, grasp_step)


def pad_still(traj: Trajectory, head: int, tail: int) -> Trajectory:
    """The demo with the robot standing still for `head` steps before it and `tail` after it: every
    quantity repeats its first (last) value, the arm commands zero motion, the gripper command holds."""

    def pad(a: np.ndarray) -> np.ndarray:
        return np.concatenate([np.repeat(a[:1], head, axis=0), a, np.repeat(a[-1:], tail, axis=0)])

    actions = pad(traj.actions)
    actions[:head, :6] = 0.0
    actions[len(actions) - tail:, :6] = 0.0
    return Trajectory(actions, pad(traj.eef_pos), pad(traj.eef_quat), pad(traj.gripper_qpos), pad(traj.cube_pos),
                      pad(traj.cube_quat), pad(traj.joints), [(s + head, e + head) for s, e in traj.pauses],
                      traj.grasp_step + head)


def flat_states(traj: Trajectory, n: int) -> np.ndarray:
    """(N, 32) flattened MuJoCo-like state: time, qpos (9), cube pose (7), qvel (9), cube velocity (6)."""
    t = (np.arange(n) / CONTROL_FREQ)[:, None]
    qvel = np.gradient(traj.joints, axis=0) * CONTROL_FREQ
    cube_vel = np.concatenate([np.gradient(traj.cube_pos, axis=0) * CONTROL_FREQ, np.zeros((n, 3))], axis=1)
    return np.concatenate([t, traj.joints, traj.cube_pos, traj.cube_quat, qvel, cube_vel], axis=1)


# --------------------------------------------------------------------------------------------
# Synthetic camera frames
# --------------------------------------------------------------------------------------------


def edge(inside: np.ndarray, size: int, noise: int) -> np.ndarray:
    """Blend weight of a disc: anti-aliased for camera-like frames, hard for clean renders.

    Hard edges keep a clean render's frames mostly identical to their predecessors, which is what
    lets the committed fixtures stay small.
    """
    alpha = np.clip(inside * size, 0, 1)
    if noise == 0:
        alpha = (alpha >= 0.5).astype(np.float32)
    return alpha[..., None]


def render_camera(rng: np.random.Generator, traj: Trajectory, size: int, camera_idx: int, wrist: bool,
                  noise: int = 2) -> np.ndarray:
    """(N, H, W, 3) uint8 frames that gzip like camera images.

    Smooth colour gradients and a table give long runs of similar bytes, a moving cube and gripper
    change each frame, and +-noise grey levels of sensor noise plus exposure flicker keep gzip from
    collapsing them: with noise 2 the ratio is about 2x, near real robomimic frames, instead of the
    ~35x of a noiseless synthetic image.  noise 0 is that clean render (for small fixtures).
    """
    n = len(traj.actions)
    yy, xx = np.meshgrid(np.linspace(0, 1, size, dtype=np.float32), np.linspace(0, 1, size, dtype=np.float32), indexing="ij")
    base_rgb = np.array([[90, 110, 140], [120, 100, 80], [70, 130, 90]][camera_idx % 3], dtype=np.float32)
    background = base_rgb + 60 * yy[..., None] * np.array([0.6, 0.8, 1.0], np.float32) + 25 * xx[..., None]
    horizon = 0.45 if not wrist else 0.2
    table = (yy > horizon)[..., None]
    background = np.where(table, np.array([150, 120, 90], np.float32) - 40 * (yy[..., None] - horizon), background)
    if noise == 0:  # clean render: flat-shaded bands, which gzip far better than a smooth gradient
        background = np.floor(background / 16) * 16

    if wrist:  # the cube seen from the gripper: large, centred, drifting with the relative pose
        rel = traj.cube_pos - traj.eef_pos
        cx = 0.5 + 3.0 * rel[:, 0]
        cy = 0.55 + 3.0 * rel[:, 1]
        radius = np.clip(0.18 - 0.3 * rel[:, 2], 0.08, 0.4)
    else:  # fixed camera: the cube is small and moves across the table
        cx = 0.5 + 2.5 * traj.cube_pos[:, 0]
        cy = 0.65 - 1.5 * (traj.cube_pos[:, 2] - 0.83) + 1.0 * traj.cube_pos[:, 1]
        radius = np.full(n, 0.07)
    frames = np.broadcast_to(background, (n, size, size, 3)).copy()
    dist = np.sqrt((xx[None] - cx[:, None, None].astype(np.float32)) ** 2 + (yy[None] - cy[:, None, None].astype(np.float32)) ** 2)
    cube_alpha = edge(radius[:, None, None].astype(np.float32) - dist, size, noise)
    frames = frames * (1 - cube_alpha) + cube_alpha * np.array([200, 40, 40], np.float32)
    if not wrist:  # the gripper as a dark blob following the end effector
        gx = 0.5 + 2.5 * traj.eef_pos[:, 0]
        gy = 0.65 - 1.5 * (traj.eef_pos[:, 2] - 0.83) + 1.0 * traj.eef_pos[:, 1] - 0.1
        gdist = np.sqrt((xx[None] - gx[:, None, None].astype(np.float32)) ** 2 + (yy[None] - gy[:, None, None].astype(np.float32)) ** 2)
        g_alpha = edge(0.06 - gdist, size, noise)
        frames = frames * (1 - g_alpha) + g_alpha * np.array([50, 50, 55], np.float32)
    if noise > 0:  # a real sensor: exposure flicker and per-pixel noise
        flicker = 1.0 + 0.015 * np.sin(np.arange(n, dtype=np.float32) / 7.0)[:, None, None, None]
        frames = frames * flicker + rng.integers(-noise, noise + 1, size=frames.shape, dtype=np.int8)
    return np.clip(frames, 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# SCIZOR scores
# --------------------------------------------------------------------------------------------


def make_subop_score(rng: np.random.Generator, n: int, pauses: list) -> np.ndarray:
    """(N,) float64: low, slowly varying scores with high contiguous stretches where the demo pauses."""
    score = 0.25 + 0.12 * smooth_signal(rng, n, 1, n_waves=2)[:, 0] + rng.normal(0, 0.02, n)
    for s, e in pauses:
        score[s:e] = rng.uniform(0.8, 0.97, e - s)
    return np.clip(score, 0.0, 1.0)


def chunk_ranges(n: int) -> np.ndarray:
    """(n_chunks, 2) int64 [start, end) rows of the 2 s dedup chunks (the last one shorter)."""
    starts = np.arange(0, n, DEDUP_CHUNK, dtype=np.int64)
    return np.stack([starts, np.minimum(starts + DEDUP_CHUNK, n)], axis=1)


def make_max_sim(rng: np.random.Generator, n_chunks: int) -> np.ndarray:
    """(n_chunks,) float64 in [0, 1] with NaN for singleton chunks, ascending chunk order."""
    sim = rng.uniform(0.3, 0.95, n_chunks)
    sim[rng.random(n_chunks) < 0.15] = np.nan
    return sim


def plant_near_duplicates(max_sims: dict, rng: np.random.Generator) -> None:
    """Guarantee a couple of chunks above 0.99 and at least one NaN in the file, so thresholds bite."""
    cells = [(name, i) for name in sorted(max_sims, key=demo_index) for i in range(len(max_sims[name]))]
    if not cells:
        return
    picks = rng.choice(len(cells), size=min(len(cells), 3), replace=False)
    for k, p in enumerate(picks):
        name, i = cells[p]
        max_sims[name][i] = np.nan if k == 2 else 0.991 + 0.008 * rng.random()


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def demo_index(name: str) -> int:
    """robomimic sorts demos by int(name[5:]); we do the same everywhere."""
    return int(name[5:])


def demo_names(seed: int, count: int, shuffle: bool) -> list:
    """Demo names in creation order; with shuffle, a gap in the numbering and a non-numeric order."""
    if not shuffle:
        return [f"demo_{i}" for i in range(count)]
    rng = rng_for(seed, STREAM_NAMES)
    numbers = list(range(count + 1))
    gap = int(rng.integers(1, count)) if count > 1 else count
    numbers.remove(gap)
    names = [f"demo_{i}" for i in numbers]
    return [names[i] for i in rng.permutation(len(names))]


def create_obs(group: h5py.Group, name: str, data: np.ndarray, compress: str) -> None:
    """Observation datasets get --compress (robomimic's dataset_states_to_obs.py compresses obs only)."""
    kwargs = {} if compress == "none" else {"compression": compress}
    group.create_dataset(name, data=data, **kwargs)


def shifted(x: np.ndarray) -> np.ndarray:
    """next_obs[t] = obs[t + 1]; the last row repeats the last observation (robomimic's writer)."""
    return np.concatenate([x[1:], x[-1:]], axis=0)


def obs_dict(traj: Trajectory, images: dict, variant: str) -> dict:
    """Observation keys as each project names them (robomimic/robosuite vs LIBERO)."""
    if variant == "libero":
        rotvec = np.cumsum(traj.actions[:, 3:6] * 0.005, axis=0)
        obs = {f"{cam}_rgb": img for cam, img in images.items()}
        obs.update(
            gripper_states=traj.gripper_qpos,
            joint_states=traj.joints[:, :7],
            ee_pos=traj.eef_pos,
            ee_ori=rotvec,
            ee_states=np.concatenate([traj.eef_pos, rotvec], axis=1),
        )
        return obs
    obs = {f"{cam}_image": img for cam, img in images.items()}
    obs.update(
        robot0_eef_pos=traj.eef_pos,
        robot0_eef_quat=traj.eef_quat,
        robot0_gripper_qpos=traj.gripper_qpos,
        object=np.concatenate([traj.cube_pos, traj.cube_quat, traj.eef_pos - traj.cube_pos], axis=1),
    )
    return obs


def write_demo(grp: h5py.Group, traj: Trajectory, images: dict, args, misc_rng: np.random.Generator, demo_no: int) -> None:
    """One demo group, datasets in the order robomimic's writer creates them."""
    n = len(traj.actions)
    variant = args.variant
    states = flat_states(traj, n)
    grp.attrs["num_samples"] = n
    grp.attrs["model_file"] = MODEL_FILE_XML
    if variant == "robomimic":
        grp.attrs["ep_meta"] = json.dumps({"lang": "lift the red cube", "demo_seed": int(args.seed * 1000 + demo_no)})
    if variant == "libero":
        grp.attrs["init_state"] = states[0]

    grp.create_dataset("actions", data=traj.actions)
    grp.create_dataset("states", data=states)
    if variant == "libero":
        robot_states = np.concatenate([traj.gripper_qpos, traj.eef_pos, traj.eef_quat], axis=1)
        grp.create_dataset("robot_states", data=robot_states)
        flags = np.zeros(n, dtype=np.uint8)
        flags[-1] = 1
        grp.create_dataset("rewards", data=flags)
        grp.create_dataset("dones", data=flags.copy())
    else:
        rewards = np.zeros(n)
        rewards[-1] = 1.0
        dones = np.zeros(n, dtype=np.int64)
        dones[-1] = 1  # done_mode 2: success state (the last one here) or trajectory end
        grp.create_dataset("rewards", data=rewards)
        grp.create_dataset("dones", data=dones)

    obs = obs_dict(traj, images, variant)
    for key, value in obs.items():
        create_obs(grp, f"obs/{key}", value, args.compress)
    if variant == "robomimic" and not args.no_next_obs:
        for key, value in obs.items():
            create_obs(grp, f"next_obs/{key}", shifted(value), args.compress)

    if variant != "libero":
        grp.create_dataset("action_dict/rel_pos", data=traj.actions[:, :3])
        grp.create_dataset("action_dict/rel_rot_axis_angle", data=traj.actions[:, 3:6])
        grp.create_dataset("action_dict/gripper", data=traj.actions[:, 6:7])
        force = 2.0 * smooth_signal(misc_rng, n, 6) + np.where(np.arange(n)[:, None] >= traj.grasp_step, 5.0, 0.0)
        grp.create_dataset("extra/force", data=force.astype(np.float32))

    if variant == "mimicgen":
        write_datagen_info(grp, traj, misc_rng, demo_no)


def write_datagen_info(grp: h5py.Group, traj: Trajectory, rng: np.random.Generator, demo_no: int) -> None:
    """MimicGen's nested per-step groups plus the per-episode src_demo_inds (length 1 on purpose)."""
    n = len(traj.actions)
    info = grp.create_group("datagen_info")
    info.attrs["env_interface_name"] = "MG_Lift"
    info.attrs["env_interface_type"] = "robosuite"
    eef_pose = pose_matrix(traj.eef_pos, traj.eef_quat)
    target = eef_pose.copy()
    target[:, :3, 3] += traj.actions[:, :3] * 0.05
    info.create_dataset("eef_pose", data=eef_pose)
    info.create_dataset("target_pose", data=target)
    info.create_dataset("gripper_action", data=traj.actions[:, 6:7])
    info.create_dataset("object_poses/cube", data=pose_matrix(traj.cube_pos, traj.cube_quat))
    grasp = (np.arange(n) >= traj.grasp_step).astype(np.int64)
    info.create_dataset("subtask_term_signals/grasp", data=grasp)
    src = int(rng.integers(0, 10))
    grp.create_dataset("src_demo_inds", data=np.array([src], dtype=np.int64))
    grp.create_dataset("src_demo_labels", data=np.full((n, 1), src, dtype=np.int64))


def write_scores(grp: h5py.Group, traj: Trajectory, rng: np.random.Generator, max_sim: np.ndarray) -> None:
    """SCIZOR's in-file layout: subop_score per step, max_sim / max_sim_idx per chunk, rows shuffled."""
    n = len(traj.actions)
    grp.create_dataset("subop_score", data=make_subop_score(rng, n, traj.pauses))
    idx = chunk_ranges(n)
    order = rng.permutation(len(idx))
    grp.create_dataset("max_sim", data=max_sim[order])
    grp.create_dataset("max_sim_idx", data=idx[order])


def env_args_json(variant: str) -> str:
    """robomimic serialises env meta with json.dumps(env.serialize(), indent=4)."""
    if variant == "libero":
        return json.dumps(
            {
                "type": 1,
                "env_name": "Libero_Tabletop_Manipulation",
                "problem_name": "libero_tabletop_manipulation",
                "bddl_file": "libero/bddl_files/libero_spatial/pick_up_the_black_bowl.bddl",
                "env_kwargs": {"robots": ["Panda"], "controller_configs": {"type": "OSC_POSE"}, "control_freq": CONTROL_FREQ},
            }
        )
    env_name = "Lift" if variant == "robomimic" else "Lift_D0"
    return json.dumps(
        {
            "env_name": env_name,
            "env_version": "1.4.1",
            "type": 1,
            "env_kwargs": {
                "has_renderer": False,
                "has_offscreen_renderer": True,
                "ignore_done": True,
                "use_object_obs": True,
                "use_camera_obs": True,
                "control_freq": CONTROL_FREQ,
                "controller_configs": {
                    "type": "OSC_POSE",
                    "input_max": 1,
                    "input_min": -1,
                    "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5],
                    "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
                    "kp": 150,
                    "damping": 1,
                    "impedance_mode": "fixed",
                    "control_delta": True,
                },
                "robots": ["Panda"],
                "camera_depths": False,
                "camera_heights": 84,
                "camera_widths": 84,
                "reward_shaping": False,
            },
        },
        indent=4,
    )


def write_file_attrs(data: h5py.Group, variant: str, total: int, n_demos: int) -> None:
    """File-level attributes; LIBERO adds its own set (format-robomimic-hdf5.md section 6)."""
    if variant == "libero":
        data.attrs["env_name"] = "Libero_Tabletop_Manipulation"
        data.attrs["problem_info"] = json.dumps(
            {
                "problem_name": "libero_tabletop_manipulation",
                "domain_name": "kitchen_table",
                "language_instruction": "pick up the black bowl and place it on the plate",
            }
        )
        data.attrs["macros_image_convention"] = "opengl"
        data.attrs["bddl_file_name"] = "libero/bddl_files/libero_spatial/pick_up_the_black_bowl.bddl"
        data.attrs["bddl_file_content"] = "(define (problem LIBERO_Tabletop_Manipulation)\n  (:domain robosuite)\n)\n"
        data.attrs["env_args"] = env_args_json(variant)
        data.attrs["num_demos"] = n_demos
        data.attrs["total"] = total
        return
    data.attrs["total"] = total
    data.attrs["env_args"] = env_args_json(variant)


def write_masks(f: h5py.File, names: list, seed: int) -> None:
    """90/10 train/valid split plus a 20_percent key, each np.array(names, dtype='S') like robomimic."""
    rng = rng_for(seed, STREAM_MASKS)
    ordered = sorted(names, key=demo_index)
    perm = [ordered[i] for i in rng.permutation(len(ordered))]
    n_valid = max(1, int(round(0.1 * len(ordered)))) if len(ordered) > 1 else 0
    valid = perm[:n_valid]
    train = perm[n_valid:]
    twenty = [ordered[i] for i in rng.choice(len(ordered), size=max(1, int(0.2 * len(ordered))), replace=False)]
    for key, members in (("train", train), ("valid", valid), ("20_percent", twenty)):
        f.create_dataset(f"mask/{key}", data=np.array(sorted(members, key=demo_index), dtype="S"))


def write_sidecar(path: str, lengths: dict, seed: int) -> None:
    """Parquet score table whose values differ from the in-file scores (other seed), NaN kept."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    episodes, frames, subop, dedup = [], [], [], []
    for name in sorted(lengths, key=demo_index):
        n = lengths[name]
        rng = rng_for(seed + SIDECAR_SEED_OFFSET, STREAM_SIDECAR, demo_index(name))
        fake_pauses = pick_pauses(rng, n)
        chunk_sim = make_max_sim(rng, len(chunk_ranges(n)))
        episodes += [name] * n
        frames.append(np.arange(n, dtype=np.int64))
        subop.append(make_subop_score(rng, n, fake_pauses))
        dedup.append(np.repeat(chunk_sim, DEDUP_CHUNK)[:n])
    table = pa.table(
        {
            "episode": pa.array(episodes, pa.string()),
            "frame": pa.array(np.concatenate(frames), pa.int64()),
            "subop_score": pa.array(np.concatenate(subop), pa.float64()),
            "dedup_max_sim": pa.array(np.concatenate(dedup), pa.float64(), from_pandas=False),
        }
    )
    pq.write_table(table, path)


def generate(args) -> tuple:
    """Write the whole file; returns (demo count, total steps)."""
    names = demo_names(args.seed, args.demos, args.shuffle_names)
    len_rng = rng_for(args.seed, STREAM_LENGTHS)
    lengths = {name: int(len_rng.integers(args.min_len, args.max_len + 1)) for name in sorted(names, key=demo_index)}
    cameras = [c for c in args.cameras.split(",") if c]
    trajs, max_sims = {}, {}
    idle = {}
    for name in names:
        trajs[name] = make_trajectory(rng_for(args.seed, STREAM_MOTION, demo_index(name)), lengths[name])
        if args.idle_ends:
            low, high = (float(v) for v in args.idle_ends.split(":"))
            idle_rng = rng_for(args.seed, STREAM_IDLE, demo_index(name))
            head, tail = (int(idle_rng.integers(int(np.ceil(low * CONTROL_FREQ)), int(high * CONTROL_FREQ) + 1))
                          for _ in range(2))
            trajs[name] = pad_still(trajs[name], head, tail)
            lengths[name] += head + tail
            idle[name] = {"length": lengths[name], "idle_start": head, "idle_end": tail}
        if args.with_scores:
            score_rng = rng_for(args.seed, STREAM_SCORE, demo_index(name))
            max_sims[name] = make_max_sim(score_rng, len(chunk_ranges(lengths[name])))
    if args.with_scores:
        plant_near_duplicates(max_sims, rng_for(args.seed, STREAM_SCORE))

    total = sum(lengths.values())
    with h5py.File(args.out, "w") as f:
        data = f.create_group("data")
        write_file_attrs(data, args.variant, total, len(names))
        for name in names:
            no = demo_index(name)
            img_rng = rng_for(args.seed, STREAM_IMAGE, no)
            images = {
                cam: render_camera(img_rng, trajs[name], args.image_size, i, "hand" in cam or "wrist" in cam,
                                   args.image_noise)
                for i, cam in enumerate(cameras)
            }
            grp = data.create_group(name)
            write_demo(grp, trajs[name], images, args, rng_for(args.seed, STREAM_MISC, no), no)
            if args.with_scores:
                write_scores(grp, trajs[name], rng_for(args.seed, STREAM_SCORE, no, 1), max_sims[name])
        if args.variant != "libero":
            write_masks(f, names, args.seed)
    if args.sidecar:
        write_sidecar(args.sidecar, lengths, args.seed)
    if args.idle_labels:
        with open(args.idle_labels, "w") as f:
            json.dump({"fps": CONTROL_FREQ, "demos": idle}, f, indent=1, sort_keys=True)
    return len(names), total


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="output .hdf5 path (overwritten)")
    parser.add_argument("--demos", type=int, default=10, help="number of demos")
    parser.add_argument("--min-len", type=int, default=60, help="shortest demo length (steps)")
    parser.add_argument("--max-len", type=int, default=140, help="longest demo length (steps, inclusive)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random stream")
    parser.add_argument("--image-size", type=int, default=84, help="square image side in pixels")
    parser.add_argument("--cameras", default="agentview,robot0_eye_in_hand", help="comma-separated camera names")
    parser.add_argument("--compress", choices=["gzip", "lzf", "none"], default="gzip",
                        help="filter for the obs/next_obs datasets (gzip = h5py's default level 4, auto chunks)")
    parser.add_argument("--image-noise", type=int, default=2,
                        help="sensor noise amplitude in grey levels (2: gzip ratio ~1.85 like camera frames; "
                             "0: a clean render without noise or flicker, ~20x, for small committed fixtures)")
    parser.add_argument("--no-next-obs", action="store_true", help="omit next_obs (like --exclude-next-obs)")
    parser.add_argument("--with-scores", action="store_true", help="write subop_score, max_sim, max_sim_idx per demo")
    parser.add_argument("--sidecar", help="also write a Parquet score table (values differ from the in-file ones)")
    parser.add_argument("--variant", choices=["robomimic", "libero", "mimicgen"], default="robomimic")
    parser.add_argument("--shuffle-names", action="store_true",
                        help="create demos in a non-numeric order with a gap in the numbering")
    parser.add_argument("--idle-ends", metavar="MIN:MAX",
                        help="pad every demo at both ends with a still stretch of MIN to MAX seconds (zero arm "
                             "motion, gripper held, every observation repeated): the planted idle of --trim-idle")
    parser.add_argument("--idle-labels", help="write the planted still stretches as JSON (with --idle-ends)")
    args = parser.parse_args(argv)
    if args.idle_labels and not args.idle_ends:
        parser.error("--idle-labels needs --idle-ends")
    if args.demos < 1 or args.min_len < 2 or args.max_len < args.min_len:
        parser.error("need --demos >= 1 and 2 <= --min-len <= --max-len")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    t0 = time.monotonic()
    demos, steps = generate(args)
    size = os.path.getsize(args.out)
    print(f"{args.out}: variant={args.variant} demos={demos} steps={steps} bytes={size} "
          f"({size / 1e6:.1f} MB) in {time.monotonic() - t0:.1f}s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
