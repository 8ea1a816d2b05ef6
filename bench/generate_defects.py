#!/usr/bin/env python3
"""Generate a robomimic-layout HDF5 benchmark with injected defects at known frames, and its labels.

Why this exists: to measure whether SCIZOR-style curation (a self-supervised progress predictor
trained on the dataset's own agentview images, then `scizor-convert score` / `prune`) removes the
transitions that lag task progress, we need a dataset where every suboptimal transition is known.
Real datasets have no such ground truth, so this script renders one.

The scene (agentview_image, an oblique camera over a table; 84x84 by default)
---------------------------------------------------------------------------
A planked wooden table with per-demo grain and tint, a wall behind it, a green goal pad, a red
cube, and a two-link grey robot arm coming in from the top edge with a parallel gripper (palm
and two fingers whose gap follows robot0_gripper_qpos) and soft shadows on the table that tell
its height.  The task is pick-and-place: from the start pose the gripper travels along a curved
path to above the cube, descends, closes on it, lifts, carries it along a curved path to above
the pad, lowers, opens and rises.  The cube moves with the gripper between the grasp and the
release.  A steady demonstration is a monotonic walk through that path: progress (position along
the path, in "nominal frames") advances by about one unit per frame, with smooth speed jitter
(about +-15 %), mild easing near the waypoints, and per-demo start / cube / goal positions, path
curvature, heights, yaw, lighting and table texture, so no two demos are alike.  Steady length:
with --pace per-demo (the default, the design of the earlier measurements) drawn from --min-len ..
--max-len frames (100-200 at 20 Hz) whatever the path, so steady demos of similar paths differ in
speed up to 2x, a spread across demonstrators that the labels call clean and that a two-frame
progress model reads as lag (docs/benchmarks.md); with --pace common one pace for every demo, set
so that the mean steady length is the middle of that range, and lengths follow the paths.  Defects
add frames on top.  Nothing in an
image changes over time but the arm, gripper, cube and shadows, plus optional per-frame Gaussian
sensor noise (--image-noise, sigma in grey levels, default 0: gzip then stores a frame in about
1.9 KB because consecutive frames share most bytes; sigma 1 costs about 13.6 KB a frame, 7x, and
leaves what a frozen-encoder progress model sees practically unchanged).

Defects (round(--defect-rate x demos) demos get 1 to --max-defects (2) each, non-overlapping)
-------------------------------------------------------------------------------------------
  pause           the robot stops: --pause-len (15-40) static transitions; state, image (up to the
                  sensor noise) and gripper do not change, arm actions are 0 (+ the 0.003 operator
                  noise every action carries).
  back_and_forth  the arm (and the cube, if carried) moves backwards along the path for
                  --back-len (10-30) frames at normal speed, then forward again at normal speed
                  over the same stretch.  Only placed in the approach (before the grasp closes)
                  or the transport (after the grasp, before the release), never across them.
  retry           a failed grasp: at the pre-grasp pose the gripper descends beside the cube
                  (missing by 4.5-6 cm), closes on nothing, opens, backs off (up and towards the
                  start) and returns to the pre-grasp pose; then the demo continues as a steady
                  one (descend, grasp, ...).  At most one per demo.
  slow            a stretch traversed at 1/--slow-factor (1/3) of the speed: --slow-len (24-60)
                  slowed transitions.

How frames are labelled
-----------------------
robomimic stores transitions: row t is (obs_t, action_t) and action_t takes obs_t to obs_{t+1}.
A frame's label therefore describes its outgoing transition t -> t+1; the last frame of a demo is
always `none`.  With that rule:
  pause           every static transition: frame t is `pause` when obs_{t+1} == obs_t because of
                  the pause.  A pause of k transitions shows k + 1 identical frames (the arrival
                  frame and k repeats); the last repeat, whose action moves again, is `none`.
  back_and_forth  the backward transitions AND the forward transitions that re-cover the same
                  ground: from the frame where the arm turns back until the frame before it is
                  back at the turning point (2 x --back-len frames, about).
  retry           the failed attempt and the back-off: every transition from the pre-grasp pose,
                  down beside the cube, closing, opening, up and back to the pre-grasp pose.  The
                  re-approach that follows is the normal descent every steady demo makes and is
                  labelled `none` (it is where a steady demo would be at that point).
  slow            every slowed transition.
  none            everything else (steady progress, including the ordinary waypoint easing).
The labels Parquet (--labels) has one row per frame of every demo: episode (utf8 demo name),
frame (int64), label (utf8: none | pause | back_and_forth | retry | slow), and progress (float64,
the fraction of the task path done at that frame, 0 .. 1: it stalls in a pause, falls and rises
again in a back_and_forth, stays at the pre-grasp value through a retry; an oracle for judging a
progress model on its own).  Its key-value metadata
`scizor.bench` holds JSON with the generator arguments and every defect as
{episode, label, start, end (exclusive), ...}, frame indices in the demo, and nominal_length
{episode: the demo's steady length in frames, progress 1.0 in nominal frames}.

File layout (robomimic, as testdata/generate_robomimic.py writes it)
----------------------------------------------------------------------
/data attrs total (int64) and env_args (JSON, env_kwargs.control_freq = 20, OSC_POSE controller
with robosuite's default limits: 0.05 m and 0.5 rad per unit action); /data/demo_<i> with attrs
num_samples (int64) and model_file; datasets actions (N, 7) float64 (OSC_POSE deltas: position
delta / 0.05 m, axis-angle delta / 0.5 rad, all in [-1, 1], gripper -1 open / +1 closed, +1 from
the first closing transition until the opening starts), rewards (float64, 1 on the last frame),
dones (int64, 1 on the last frame), states (N, 24) float64 (eef pos 3, eef quat xyzw 4, finger
qpos 2, cube pos 3, cube quat 4, eef velocity 3, finger velocity 2, cube velocity 3; a velocity is
the commanded one of the frame's outgoing transition, (x_{t+1} - x_t) * 20 Hz, 0 on the last
frame, and there is no time entry, so the state is constant over a pause's labelled frames),
obs/agentview_image (N, H, W, 3) uint8, obs/robot0_eef_pos, obs/robot0_eef_quat,
obs/robot0_gripper_qpos and obs/object (cube pos, cube quat, eef - cube) float64.  No next_obs
(like robomimic's --exclude-next-obs).  /mask/train and /mask/valid (90 / 10) are fixed-length
byte strings.  --compress gzip (default; h5py's level 4, automatic chunks) applies to obs/*.

Everything is deterministic: each random stream is a numpy Generator seeded from (--seed, demo,
purpose); the same arguments give the same contents (byte-identical HDF5 with the same h5py / HDF5).

Default size and time (2 CPU cores, h5py 3.16, numpy 2.4): 60 demos, 30 defective with 43
defects, 10 875 frames (9 281 none, 246 pause, 445 back_and_forth, 484 retry, 419 slow), 20.2 MB
gzip, about 20 s.

Reading the results
-------------------
SCIZOR's per-frame score averages the 2 s windows that start at or before a frame and discounts
the future back onto it, so even a perfect progress model spreads a defect's score over the ~40
frames before and after it: removals next to a defect are expected, and strict precision has a
ceiling well below 1.  With an oracle progress model (two-hot probabilities from the labels'
progress column) and `score` at the robomimic preset (remove the top 29.3 %) on the default
dataset: defect recall 0.90 (pause 0.80, back_and_forth 0.91, retry 1.00, slow 0.83), precision
0.45, 0.80 when removals within 20 frames of a defect count (eval_defects.py --tolerance 20), and
19 % of the clean frames removed.  Compare a trained model against those numbers, not against 1.

Examples:
  target/venv/bin/python bench/generate_defects.py --out /tmp/defects.hdf5 --labels /tmp/defects_labels.parquet
  target/venv/bin/python bench/generate_defects.py --out d.hdf5 --labels l.parquet --demos 200 --seed 3 \\
      --defect-rate 0.3 --contact-sheet sheet.png
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time
import zlib
from dataclasses import dataclass, field

import h5py
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testdata"))
from generate_robomimic import (  # noqa: E402  (the shared robomimic layout conventions)
    CONTROL_FREQ,
    MODEL_FILE_XML,
    env_args_json,
    rng_for,
    smooth_signal,
)

LABELS = ("none", "pause", "back_and_forth", "retry", "slow")
DEFECT_TYPES = LABELS[1:]

# Purpose ids of the per-demo random streams.
STREAM_SCENE, STREAM_SPEED, STREAM_DEFECTS, STREAM_IMAGE, STREAM_ACTION = 21, 22, 23, 24, 25
STREAM_SELECT, STREAM_MASKS, STREAM_LENGTHS, STREAM_TEXTURE = 30, 31, 32, 33

POS_SCALE = 0.05  # m per unit OSC_POSE input (robosuite default output_max)
ROT_SCALE = 0.5  # rad per unit OSC_POSE input
ACTION_NOISE = 0.003  # operator noise on every arm action dimension
HALF = 0.025  # cube half size (m); the cube's centre rests at z = HALF
FINGER_OPEN = 0.04  # finger joint qpos when open (gap 8 cm)
G_ON_CUBE = 2 * HALF / (2 * FINGER_OPEN)  # gripper opening fraction when closed on the cube
G_EMPTY = 0.05  # opening fraction when closed on nothing
CLOSE_FRAMES, RELEASE_FRAMES = 8.0, 6.0  # nominal frames of the grasp and release
EASE = 0.35  # share of smoothstep easing in each path segment (0: constant speed)


# --------------------------------------------------------------------------------------------
# The task path: pose as a function of progress u (nominal frames)
# --------------------------------------------------------------------------------------------


@dataclass
class Pose:
    pos: np.ndarray  # (3,) fingertip centre, metres, table at z = 0
    yaw: float
    g: float  # gripper opening fraction, 1 = open


@dataclass
class Segment:
    u0: float
    u1: float
    p0: np.ndarray
    ctrl: np.ndarray
    p1: np.ndarray
    yaw0: float
    yaw1: float
    g0: float
    g1: float


def ease(tau):
    return (1 - EASE) * tau + EASE * tau * tau * (3 - 2 * tau)


def bezier(p0, c, p1, s):
    return (1 - s) ** 2 * p0 + 2 * (1 - s) * s * c + s ** 2 * p1


@dataclass
class Scene:
    start: np.ndarray
    cube: np.ndarray  # (3,) resting centre
    goal: np.ndarray  # (3,) placed centre
    segments: list
    u_pregrasp: float  # arrival above the cube
    u_grasp: float  # the gripper starts closing
    u_attach: float  # closed: the cube moves with the gripper from here
    u_release: float  # the gripper starts opening: the cube stays on the pad
    total: float
    cube_yaw: float
    light: np.ndarray  # (3,) per-channel gain
    cam_shift: np.ndarray  # (2,) pixels (84-px units)
    path: float  # the path's weighted length (m): nominal frames = fixed frames + path x frames per metre

    def pose(self, u: float) -> Pose:
        u = min(max(u, 0.0), self.total)
        for seg in self.segments:
            if u <= seg.u1:
                break
        tau = 0.0 if seg.u1 <= seg.u0 else (u - seg.u0) / (seg.u1 - seg.u0)
        s = ease(tau)
        return Pose(bezier(seg.p0, seg.ctrl, seg.p1, s), seg.yaw0 + (seg.yaw1 - seg.yaw0) * s,
                    seg.g0 + (seg.g1 - seg.g0) * tau)

    def cube_at(self, u: float, pose: Pose):
        """The cube's centre and yaw at progress u (the gripper pose at u is given)."""
        if u < self.u_attach:
            return self.cube.copy(), self.cube_yaw
        if u < self.u_release:
            return pose.pos.copy(), pose.yaw
        placed = self.pose(self.u_release)
        return np.array([placed.pos[0], placed.pos[1], HALF]), placed.yaw


def make_scene(rng: np.random.Generator, length: int) -> Scene:
    start = np.array([rng.uniform(-0.25, -0.17), rng.uniform(0.09, 0.16), rng.uniform(0.14, 0.18)])
    cube = np.array([rng.uniform(-0.13, -0.05), rng.uniform(-0.07, 0.03), HALF])
    goal = np.array([rng.uniform(0.10, 0.19), rng.uniform(-0.06, 0.06), HALF])
    z_pre, z_lift = rng.uniform(0.09, 0.11), rng.uniform(0.11, 0.14)
    yaw_start = rng.uniform(-0.3, 0.3)
    cube_yaw = rng.uniform(-0.4, 0.4)
    yaw_goal = cube_yaw + rng.uniform(-0.4, 0.4)
    pre = np.array([cube[0], cube[1], z_pre])
    grasp = cube.copy()
    lift = np.array([cube[0], cube[1], z_lift])
    above_goal = np.array([goal[0], goal[1], z_lift])
    place = goal.copy()
    retreat = np.array([goal[0] - rng.uniform(0.0, 0.03), goal[1] + rng.uniform(0.0, 0.03), rng.uniform(0.13, 0.16)])

    def curved(p0, p1, bend, lift_z):
        d = p1 - p0
        perp = np.array([-d[1], d[0], 0.0])
        return (p0 + p1) / 2 + bend * perp + np.array([0, 0, lift_z])

    def straight(p0, p1):
        return (p0 + p1) / 2

    # (end point, control point, yaw1, g1, weight); the weight turns distance into nominal time
    moves = [
        ("approach", pre, curved(start, pre, rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.03)), cube_yaw, 1.0, 1.0),
        ("descend", grasp, straight(pre, grasp), cube_yaw, 1.0, 1.6),
        ("close", grasp, grasp, cube_yaw, G_ON_CUBE, None),
        ("lift", lift, straight(grasp, lift), cube_yaw, G_ON_CUBE, 1.6),
        ("transport", above_goal, curved(lift, above_goal, rng.uniform(-0.3, 0.3), rng.uniform(0.02, 0.05)),
         yaw_goal, G_ON_CUBE, 1.0),
        ("lower", place, straight(above_goal, place), yaw_goal, G_ON_CUBE, 1.6),
        ("release", place, place, yaw_goal, 1.0, None),
        ("retreat", retreat, straight(place, retreat), yaw_goal, 1.0, 1.3),
    ]
    fixed = {"close": CLOSE_FRAMES, "release": RELEASE_FRAMES}
    p, dists = start, []
    for name, p1, ctrl, _, _, w in moves:
        dists.append(0.0 if w is None else w * (np.linalg.norm(ctrl - p) + np.linalg.norm(p1 - ctrl)))
        p = p1
    travel = (length - sum(fixed.values())) / sum(dists)
    segments, keys = [], {}
    u, p, yaw, g = 0.0, start, yaw_start, 1.0
    for (name, p1, ctrl, yaw1, g1, w), dist in zip(moves, dists):
        dur = fixed.get(name, dist * travel)
        segments.append(Segment(u, u + dur, p, ctrl, p1, yaw, yaw1, g, g1))
        keys[name] = (u, u + dur)
        u, p, yaw, g = u + dur, p1, yaw1, g1
    light = rng.uniform(0.88, 1.12) * (1 + rng.normal(0, 0.03, 3))
    return Scene(start, cube, goal, segments, keys["approach"][1], keys["close"][0], keys["close"][1],
                 keys["release"][0], u, cube_yaw, light, rng.uniform(-1.5, 1.5, 2), sum(dists))


# --------------------------------------------------------------------------------------------
# Defects: placement in progress space, then the frame-by-frame timeline
# --------------------------------------------------------------------------------------------


@dataclass
class Defect:
    label: str
    u0: float  # where it starts in progress (nominal frames)
    u1: float  # where it ends (the same point for pause and retry)
    frames: int  # pause: static transitions; back_and_forth: backward frames; slow: slowed frames
    miss: np.ndarray = field(default_factory=lambda: np.zeros(3))  # retry: lateral miss offset


def place_defect(rng: np.random.Generator, kind: str, scene: Scene, taken: list, args) -> Defect | None:
    """A random non-overlapping position for one defect (None if 100 tries fail)."""
    gap = 8.0  # nominal frames of steady motion kept between two defects
    T = scene.total
    for _ in range(100):
        if kind == "pause":
            k = int(rng.integers(args.pause_len[0], args.pause_len[1] + 1))
            u = rng.uniform(8, T - 8)
            d = Defect(kind, u, u, k)
        elif kind == "slow":
            k = int(rng.integers(args.slow_len[0], args.slow_len[1] + 1))
            span = k / args.slow_factor
            if T - 10 - span <= 5:
                continue
            a = rng.uniform(5, T - 5 - span)
            d = Defect(kind, a, a + span, k)
        elif kind == "back_and_forth":
            k = int(rng.integers(args.back_len[0], args.back_len[1] + 1))
            regions = [(3.0, scene.u_grasp - 1.0), (scene.u_attach + 1.0, scene.u_release - 1.0)]
            regions = [(lo, hi) for lo, hi in regions if hi - lo >= k]
            if not regions:
                continue
            lo, hi = regions[int(rng.integers(len(regions)))]
            turn = rng.uniform(lo + k, hi)
            d = Defect(kind, turn - k, turn, k)
        elif kind == "retry":
            if any(t.label == "retry" for t in taken):
                return None
            ang = rng.uniform(0, 2 * np.pi)
            miss = rng.uniform(0.045, 0.06) * np.array([np.cos(ang), np.sin(ang), 0.0])
            d = Defect(kind, scene.u_pregrasp, scene.u_pregrasp, 0, miss)
        else:
            raise ValueError(kind)
        if all(d.u0 > t.u1 + gap or d.u1 < t.u0 - gap for t in taken):
            return d
    return None


class Timeline:
    """Frames of one demo: gripper pose, cube pose and the label of each frame's outgoing transition."""

    def __init__(self, scene: Scene, rates: np.ndarray):
        self.scene, self.rates = scene, rates
        self.pos, self.yaw, self.g, self.cube, self.cube_yaw, self.labels = [], [], [], [], [], []
        self.progress = []  # task-path progress of each frame, nominal frames (constant through a retry)
        self.u = 0.0
        self.events = []  # one dict per injected defect: label, start, end (frames, end exclusive), details
        self.emit_u(0.0, None)

    def rate(self) -> float:
        return float(self.rates[min(len(self.pos), len(self.rates) - 1)])

    def emit(self, pose: Pose, cube, cube_yaw, label, u: float) -> None:
        if label is not None:
            self.labels[-1] = label  # the transition into this frame belongs to the previous frame
        self.pos.append(pose.pos)
        self.yaw.append(pose.yaw)
        self.g.append(pose.g)
        self.cube.append(cube)
        self.cube_yaw.append(cube_yaw)
        self.labels.append("none")
        self.progress.append(u)

    def emit_u(self, u: float, label) -> None:
        pose = self.scene.pose(u)
        cube, cube_yaw = self.scene.cube_at(u, pose)
        self.emit(pose, cube, cube_yaw, label, u)

    def advance_to(self, target: float, label="none", factor=1.0) -> None:
        """Step forward until progress reaches target; the last step absorbs a short remainder."""
        while self.u < target - 1e-9:
            step = self.rate() * factor
            self.u = target if target - self.u < 1.3 * step else self.u + step
            self.emit_u(self.u, label)

    def pause(self, k: int) -> None:
        for _ in range(k):
            self.emit_u(self.u, "pause")

    def back_and_forth(self, k: int, distance: float) -> None:
        turn = self.u
        w = np.array([self.rates[min(len(self.pos) + j, len(self.rates) - 1)] for j in range(k)])
        back = turn - distance * np.cumsum(w) / w.sum()
        for u in back:
            self.emit_u(u, "back_and_forth")
        self.u = float(back[-1])
        self.advance_to(turn, "back_and_forth")

    def retry(self, rng: np.random.Generator, miss: np.ndarray) -> None:
        sc = self.scene
        pre = sc.pose(self.u)
        cube, cube_yaw = sc.cube_at(self.u, pre)
        descend = next(s for s in sc.segments if abs(s.u0 - sc.u_pregrasp) < 1e-9)
        n_down = max(6, int(round((descend.u1 - descend.u0) * rng.uniform(0.9, 1.2))))
        missed = np.array([pre.pos[0] + miss[0], pre.pos[1] + miss[1], HALF + 0.003])
        for j in range(1, n_down + 1):
            s = ease(j / n_down)
            self.emit(Pose((1 - s) * pre.pos + s * missed, pre.yaw, 1.0), cube, cube_yaw, "retry", self.u)
        n_close, n_open = 7, 6
        for j in range(1, n_close + 1):
            self.emit(Pose(missed, pre.yaw, 1.0 + (G_EMPTY - 1.0) * j / n_close), cube, cube_yaw, "retry", self.u)
        for j in range(1, n_open + 1):
            self.emit(Pose(missed, pre.yaw, G_EMPTY + (1.0 - G_EMPTY) * j / n_open), cube, cube_yaw, "retry", self.u)
        toward_start = sc.start[:2] - pre.pos[:2]
        toward_start = toward_start / max(np.linalg.norm(toward_start), 1e-9)
        ctrl = (missed + pre.pos) / 2 + np.array([*(rng.uniform(0.03, 0.06) * toward_start), rng.uniform(0.03, 0.05)])
        n_back = int(rng.integers(10, 17))
        for j in range(1, n_back + 1):
            p = pre.pos.copy() if j == n_back else bezier(missed, ctrl, pre.pos, ease(j / n_back))
            self.emit(Pose(p, pre.yaw, 1.0), cube, cube_yaw, "retry", self.u)


def build_demo(scene: Scene, rates: np.ndarray, defects: list, rng: np.random.Generator, slow_factor: float) -> Timeline:
    tl = Timeline(scene, rates)
    for d in sorted(defects, key=lambda d: d.u0):
        tl.advance_to(d.u1 if d.label == "back_and_forth" else d.u0)
        start = len(tl.pos) - 1  # the frame whose outgoing transition is the first defective one
        extra = {}
        if d.label == "pause":
            tl.pause(d.frames)
            extra = {"static_transitions": d.frames}
        elif d.label == "slow":
            tl.advance_to(d.u1, "slow", 1.0 / slow_factor)
            extra = {"slow_factor": slow_factor}
        elif d.label == "back_and_forth":
            tl.back_and_forth(d.frames, d.u1 - d.u0)
            extra = {"backward_frames": d.frames, "turn_frame": start, "reversal_frame": start + d.frames}
        elif d.label == "retry":
            tl.retry(rng, d.miss)
            extra = {"miss_m": round(float(np.linalg.norm(d.miss)), 4)}
        end = len(tl.pos) - 1
        assert all(l == d.label for l in tl.labels[start:end]), (d.label, start, end)
        tl.events.append({"label": d.label, "start": start, "end": end, **extra})
    tl.advance_to(scene.total)
    return tl


def label_runs(labels: list) -> list:
    """[(label, start, end)] maximal runs of one non-none label, end exclusive."""
    runs, t = [], 0
    while t < len(labels):
        if labels[t] == "none":
            t += 1
            continue
        e = t
        while e < len(labels) and labels[e] == labels[t]:
            e += 1
        runs.append((labels[t], t, e))
        t = e
    return runs


# --------------------------------------------------------------------------------------------
# Arrays of one demo
# --------------------------------------------------------------------------------------------


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """xyzw quaternions of a rotation about z."""
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)


def down_yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """xyzw of Rz(yaw) * Rx(pi): a gripper pointing down, turned by yaw."""
    return np.stack([np.cos(yaw / 2), np.sin(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw)], axis=1)


TABLE_Z = 0.8  # robosuite-like world height of the table top (only the low-dim obs use it)


def demo_arrays(tl: Timeline, rng: np.random.Generator) -> dict:
    pos = np.array(tl.pos)
    yaw = np.array(tl.yaw)
    g = np.array(tl.g)
    cube = np.array(tl.cube)
    cube_yaw = np.array(tl.cube_yaw)
    n = len(pos)
    eef_pos = pos + np.array([0, 0, TABLE_Z])
    cube_pos = cube + np.array([0, 0, TABLE_Z])
    eef_quat = down_yaw_quat(yaw)
    cube_quat = yaw_quat(cube_yaw)
    fingers = FINGER_OPEN * g[:, None] * np.array([1.0, -1.0])

    actions = np.zeros((n, 7))
    actions[:-1, :3] = np.diff(pos, axis=0) / POS_SCALE
    actions[:-1, 5] = np.diff(yaw) / ROT_SCALE
    actions[:, :6] += rng.normal(0, ACTION_NOISE, (n, 6))
    actions[:, :6] = np.clip(actions[:, :6], -1, 1)
    dg = np.append(np.diff(g), 0.0)
    closed_now = np.where(dg < -1e-9, 1.0, np.where(dg > 1e-9, -1.0, np.where(g < 0.99, 1.0, -1.0)))
    actions[:, 6] = closed_now

    def vel(x):  # the commanded velocity of the outgoing transition, so a paused frame's state is constant
        v = np.zeros_like(x)
        v[:-1] = np.diff(x, axis=0) * CONTROL_FREQ
        return v

    states = np.concatenate([eef_pos, eef_quat, fingers, cube_pos, cube_quat, vel(eef_pos), vel(fingers), vel(cube_pos)],
                            axis=1)
    rewards = np.zeros(n)
    rewards[-1] = 1.0
    dones = np.zeros(n, dtype=np.int64)
    dones[-1] = 1
    return dict(pos=pos, g=g, cube=cube, actions=actions,
                states=states, rewards=rewards, dones=dones, eef_pos=eef_pos, eef_quat=eef_quat, fingers=fingers,
                object=np.concatenate([cube_pos, cube_quat, eef_pos - cube_pos], axis=1))


# --------------------------------------------------------------------------------------------
# Rendering (all geometry in 84-pixel units, scaled to --image-size)
# --------------------------------------------------------------------------------------------


def project(scene: Scene, x, y, z):
    """World (m, table at z = 0) to image (col, row) in 84-px units: an oblique camera from the front."""
    return 42 + scene.cam_shift[0] + 140 * x, 50 + scene.cam_shift[1] - 105 * y - 125 * z


def lowfreq(rng, size, cells):
    """Smooth random field in [-1, 1]: a random grid upsampled bilinearly."""
    grid = rng.uniform(-1, 1, (cells + 1, cells + 1))
    c = np.linspace(0, cells, size)
    i = np.minimum(c.astype(int), cells - 1)
    f = c - i
    rows = grid[i] * (1 - f)[:, None] + grid[i + 1] * f[:, None]
    return rows[:, i] * (1 - f)[None] + rows[:, i + 1] * f[None]


def render_background(scene: Scene, rng: np.random.Generator, size: int):
    k = 84.0 / size
    yy, xx = np.meshgrid((np.arange(size) + 0.5) * k, (np.arange(size) + 0.5) * k, indexing="ij")
    _, far_row = project(scene, 0, 0.30, 0)
    table = np.array([155, 112, 72], np.float32) * (1 + rng.normal(0, 0.04, 3)).astype(np.float32)
    plank_h = rng.uniform(7, 10)
    plank = np.floor((yy - far_row) / plank_h)
    tint = rng.uniform(-1, 1, 64)[(plank.astype(int) % 64)]
    grain = np.sin(2 * np.pi * (xx / rng.uniform(5, 9) + 2.5 * lowfreq(rng, size, 4) + 0.37 * plank))
    blotch = lowfreq(rng, size, 6)
    shade = 1 + 0.07 * tint + 0.06 * grain + 0.06 * blotch + 0.12 * (yy - far_row) / 84
    img = table[None, None] * shade[..., None]
    seam = np.abs(((yy - far_row) / plank_h) % 1.0 - 0.5) > 0.5 - 0.6 * k / plank_h
    img = np.where(seam[..., None], img * 0.75, img)
    wall_col = np.array([118, 128, 146], np.float32) * (1 + rng.normal(0, 0.04, 3)).astype(np.float32)
    panel = (np.abs(((xx + rng.uniform(0, 21)) / 21.0) % 1.0 - 0.5) > 0.5 - 0.7 * k / 21.0)
    wall = wall_col[None, None] * (0.85 + 0.25 * (yy / max(far_row, 1)))[..., None] * (1 + 0.03 * blotch[..., None])
    wall = np.where(panel[..., None], wall * 0.82, wall)
    img = np.where((yy < far_row)[..., None], wall, img)
    edge = np.abs(yy - far_row) < 0.8
    img = np.where(edge[..., None], img * 0.6, img)
    # goal pad: a green square on the table with a darker rim
    gc, gr = project(scene, scene.goal[0], scene.goal[1], 0)
    sdf = box_sdf(xx, yy, gc, gr, 6.0, 4.5)
    pad = np.clip(0.5 - sdf / k, 0, 1)[..., None]
    rim = np.clip(0.5 - np.abs(sdf + 0.6) / k, 0, 1)[..., None]
    img = img * (1 - pad) + pad * np.array([72, 150, 84], np.float32)
    img = img * (1 - rim) + rim * np.array([40, 95, 50], np.float32)
    return img.astype(np.float32), xx.astype(np.float32), yy.astype(np.float32), k


def box_sdf(xx, yy, cx, cy, hw, hh):
    qx = np.abs(xx - cx) - hw
    qy = np.abs(yy - cy) - hh
    return np.sqrt(np.maximum(qx, 0) ** 2 + np.maximum(qy, 0) ** 2) + np.minimum(np.maximum(qx, qy), 0)


def capsule_sdf(xx, yy, ax, ay, bx, by, r):
    dx, dy = bx - ax, by - ay
    t = np.clip(((xx - ax) * dx + (yy - ay) * dy) / np.maximum(dx * dx + dy * dy, 1e-6), 0, 1)
    return np.sqrt((xx - ax - t * dx) ** 2 + (yy - ay - t * dy) ** 2) - r


def blend(img, alpha, color):
    a = alpha[..., None]
    return img * (1 - a) + a * np.asarray(color, np.float32)


def render_frames(scene: Scene, arrays: dict, size: int, noise: float, tex_rng, img_rng) -> np.ndarray:
    bg, xx0, yy0, k = render_background(scene, tex_rng, size)
    pos, g, cube = arrays["pos"], arrays["g"], arrays["cube"]
    n = len(pos)
    out = np.empty((n, size, size, 3), np.uint8)
    base_c, base_r = 42 + scene.cam_shift[0] + 4, -10.0
    step = max(1, int(2_000_000 // (size * size)))
    for lo in range(0, n, step):
        sl = slice(lo, min(n, lo + step))
        m = sl.stop - sl.start
        xx, yy = xx0[None], yy0[None]

        def col(v):
            return v.astype(np.float32)[:, None, None]

        img = np.broadcast_to(bg, (m, size, size, 3)).copy()
        p, gg, cb = pos[sl], g[sl], cube[sl]
        # shadows: the gripper's (wider and fainter when high) and the cube's when lifted
        sc, sr = project(scene, p[:, 0], p[:, 1], 0)
        z = p[:, 2]
        rx, ry = 5.0 + 22 * z, 2.2 + 8 * z
        d = np.sqrt(((xx - col(sc)) / col(rx)) ** 2 + ((yy - col(sr)) / col(ry)) ** 2)
        img *= (1 - col(np.clip(0.42 - 1.6 * z, 0.12, 0.4)) * np.clip((1 - d) / 0.4, 0, 1))[..., None]
        lifted = cb[:, 2] - HALF
        oc, orow = project(scene, cb[:, 0], cb[:, 1], 0)
        d = np.sqrt(((xx - col(oc)) / 4.5) ** 2 + ((yy - col(orow)) / 2.2) ** 2)
        img *= (1 - col(np.clip(8 * lifted, 0, 0.3)) * np.clip((1 - d) / 0.4, 0, 1))[..., None]
        # the cube: front face and top face
        fc, ftop = project(scene, cb[:, 0], cb[:, 1] - HALF, cb[:, 2] + HALF)
        _, fbot = project(scene, cb[:, 0], cb[:, 1] - HALF, cb[:, 2] - HALF)
        _, ttop = project(scene, cb[:, 0], cb[:, 1] + HALF, cb[:, 2] + HALF)
        hw = 140 * HALF
        sdf = box_sdf(xx, yy, col(fc), col((ftop + fbot) / 2), hw, col((fbot - ftop) / 2))
        img = blend(img, np.clip(0.5 - sdf / k, 0, 1), (150, 32, 30))
        sdf = box_sdf(xx, yy, col(fc), col((ttop + ftop) / 2), hw, col((ftop - ttop) / 2))
        img = blend(img, np.clip(0.5 - sdf / k, 0, 1), (212, 52, 44))
        # the arm: two links from a base above the image to the wrist, elbow to the left
        tc, tr = project(scene, p[:, 0], p[:, 1], p[:, 2])
        persp = 1 + 1.2 * (z - HALF)
        wr = tr - 9.5 * persp
        dx, dy = tc - base_c, wr - base_r
        dist = np.sqrt(dx * dx + dy * dy)
        link = 36.0
        h = np.sqrt(np.maximum(link * link - dist * dist / 4, 0))
        ec = base_c + dx / 2 - dy / np.maximum(dist, 1e-6) * h * 0.6
        er = base_r + dy / 2 + dx / np.maximum(dist, 1e-6) * h * 0.6
        sdf = np.minimum(capsule_sdf(xx, yy, base_c, base_r, col(ec), col(er), 3.6),
                         capsule_sdf(xx, yy, col(ec), col(er), col(tc), col(wr), 3.0 * col(persp)))
        img = blend(img, np.clip(0.5 - sdf / k, 0, 1), (128, 130, 138))
        sdf = np.sqrt((xx - col(ec)) ** 2 + (yy - col(er)) ** 2) - 3.2
        img = blend(img, np.clip(0.5 - sdf / k, 0, 1), (96, 98, 106))
        # palm and fingers (gap = the finger opening)
        sdf = box_sdf(xx, yy, col(tc), col(tr - 8.0 * persp), 7.0 * col(persp), 1.8 * col(persp))
        img = blend(img, np.clip(0.5 - sdf / k, 0, 1), (58, 60, 66))
        gap = 140 * 2 * FINGER_OPEN * gg * persp
        for side in (-1, 1):
            fx = tc + side * (gap / 2 + 1.1 * persp)
            sdf = box_sdf(xx, yy, col(fx), col(tr - 3.2 * persp), 1.1 * col(persp), 4.2 * col(persp))
            img = blend(img, np.clip(0.5 - sdf / k, 0, 1), (40, 41, 46))
        img *= scene.light.astype(np.float32)
        if noise > 0:
            img += img_rng.normal(0, noise, img.shape).astype(np.float32)
        out[sl] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def bench_env_args(size: int) -> str:
    env = json.loads(env_args_json("robomimic"))
    env["env_name"] = "SyntheticPickPlaceDefects"
    env["env_kwargs"]["camera_heights"] = size
    env["env_kwargs"]["camera_widths"] = size
    env["env_kwargs"]["camera_names"] = ["agentview"]
    assert env["env_kwargs"]["control_freq"] == CONTROL_FREQ == 20
    return json.dumps(env, indent=4)


def write_demo(grp: h5py.Group, arrays: dict, images: np.ndarray, compress: str) -> None:
    n = len(arrays["actions"])
    grp.attrs["num_samples"] = np.int64(n)
    grp.attrs["model_file"] = MODEL_FILE_XML
    grp.create_dataset("actions", data=arrays["actions"])
    grp.create_dataset("states", data=arrays["states"])
    grp.create_dataset("rewards", data=arrays["rewards"])
    grp.create_dataset("dones", data=arrays["dones"])
    kw = {} if compress == "none" else {"compression": compress}
    grp.create_dataset("obs/agentview_image", data=images, **kw)
    grp.create_dataset("obs/robot0_eef_pos", data=arrays["eef_pos"], **kw)
    grp.create_dataset("obs/robot0_eef_quat", data=arrays["eef_quat"], **kw)
    grp.create_dataset("obs/robot0_gripper_qpos", data=arrays["fingers"], **kw)
    grp.create_dataset("obs/object", data=arrays["object"], **kw)


def write_masks(f: h5py.File, names: list, seed: int) -> None:
    rng = rng_for(seed, STREAM_MASKS)
    perm = [names[i] for i in rng.permutation(len(names))]
    n_valid = max(1, int(round(0.1 * len(names)))) if len(names) > 1 else 0
    order = {name: i for i, name in enumerate(names)}
    for key, members in (("train", perm[n_valid:]), ("valid", perm[:n_valid])):
        f.create_dataset(f"mask/{key}", data=np.array(sorted(members, key=order.get), dtype="S"))


def write_labels(path: str, per_demo: list, args, defects: list, nominal: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    episodes, frames, labels, progress = [], [], [], []
    for name, labs, prog in per_demo:
        episodes += [name] * len(labs)
        frames.append(np.arange(len(labs), dtype=np.int64))
        labels += labs
        progress.append(prog)
    table = pa.table({
        "episode": pa.array(episodes, pa.string()),
        "frame": pa.array(np.concatenate(frames), pa.int64()),
        "label": pa.array(labels, pa.string()),
        "progress": pa.array(np.concatenate(progress), pa.float64()),
    })
    meta = {"generator": "bench/generate_defects.py", "args": {k: v for k, v in vars(args).items()},
            "labels": list(LABELS), "label_rule": "a frame's label describes its outgoing transition t -> t+1",
            "defects": defects, "nominal_length": nominal}
    table = table.replace_schema_metadata({"scizor.bench": json.dumps(meta)})
    pq.write_table(table, path)


def choose_defects(args, names: list) -> dict:
    """{demo name: [defect type, ...]}: round(rate * N) demos, types balanced round-robin."""
    rng = rng_for(args.seed, STREAM_SELECT)
    n_bad = int(round(args.defect_rate * len(names)))
    bad = sorted(rng.permutation(len(names))[:n_bad].tolist())
    types = list(args.defect_types)
    order = [types[i] for i in rng.permutation(len(types))]
    plan, k = {}, 0
    for i in bad:
        count = 1 + int((rng.random(args.max_defects - 1) < args.extra_defect_prob).sum())
        chosen = []
        for _ in range(count):
            t = order[k % len(order)]
            k += 1
            if t == "retry" and "retry" in chosen and len(order) > 1:
                t = order[k % len(order)]
                k += 1
            chosen.append(t)
        plan[names[i]] = chosen
    return plan


def generate(args):
    names = [f"demo_{i}" for i in range(args.demos)]
    len_rng = rng_for(args.seed, STREAM_LENGTHS)
    lengths = [int(len_rng.integers(args.min_len, args.max_len + 1)) for _ in names]
    if args.pace == "common":
        # Every steady demo moves at one pace (frames per metre of path), set so that the mean
        # steady length is the middle of --min-len..--max-len: lengths then differ only as
        # the paths do (and the within-demo speed jitter stays).
        paths = [make_scene(rng_for(args.seed, STREAM_SCENE, i), 100).path for i in range(len(names))]
        fixed = CLOSE_FRAMES + RELEASE_FRAMES
        pace = ((args.min_len + args.max_len) / 2 - fixed) / np.mean(paths)
        lengths = [int(round(fixed + pace * path)) for path in paths]
    plan = choose_defects(args, names)
    per_demo, defects_meta, sheet, nominal = [], [], None, {}
    total = 0
    with h5py.File(args.out, "w") as f:
        data = f.create_group("data")
        data.attrs["total"] = np.int64(0)
        data.attrs["env_args"] = bench_env_args(args.image_size)
        for i, name in enumerate(names):
            scene = make_scene(rng_for(args.seed, STREAM_SCENE, i), lengths[i])
            srng = rng_for(args.seed, STREAM_SPEED, i)
            rates = np.clip(np.exp(0.12 * smooth_signal(srng, 4000, 1)[:, 0]) * (1 + srng.normal(0, 0.03, 4000)),
                            0.6, 1.6)
            drng = rng_for(args.seed, STREAM_DEFECTS, i)
            placed = []
            for kind in plan.get(name, []):
                d = place_defect(drng, kind, scene, placed, args)
                if d is None and not placed:  # the planned type does not fit: any type, so the demo gets one
                    for alt in args.defect_types:
                        d = place_defect(drng, alt, scene, placed, args)
                        if d is not None:
                            break
                if d is not None:
                    placed.append(d)
            tl = build_demo(scene, rates, placed, drng, args.slow_factor)
            arrays = demo_arrays(tl, rng_for(args.seed, STREAM_ACTION, i))
            images = render_frames(scene, arrays, args.image_size, args.image_noise,
                                   rng_for(args.seed, STREAM_TEXTURE, i), rng_for(args.seed, STREAM_IMAGE, i))
            write_demo(data.create_group(name), arrays, images, args.compress)
            total += len(tl.labels)
            per_demo.append((name, tl.labels, np.array(tl.progress) / scene.total))
            nominal[name] = round(scene.total, 6)
            for event in tl.events:
                defects_meta.append({"episode": name, **event})
            if args.contact_sheet:
                rank = (len(set(tl.labels) - {"none"}), len(tl.events))
                if (name == args.sheet_demo) or (args.sheet_demo is None and rank[0] > 0
                                                  and (sheet is None or rank > sheet[0])):
                    sheet = (rank, name, images, tl.labels)
        data.attrs["total"] = np.int64(total)
        write_masks(f, names, args.seed)
    write_labels(args.labels, per_demo, args, defects_meta, nominal)
    if args.contact_sheet:
        if sheet is None:
            sys.exit(f"--contact-sheet: no {'demo ' + args.sheet_demo if args.sheet_demo else 'defective demo'}")
        write_contact_sheet(args.contact_sheet, sheet[1], sheet[2], sheet[3])
    return len(names), total, per_demo, defects_meta


# --------------------------------------------------------------------------------------------
# Contact sheet (PNG without PIL)
# --------------------------------------------------------------------------------------------

FONT = {  # 3x5 glyphs
    "0": "###,#.#,#.#,#.#,###", "1": ".#.,##.,.#.,.#.,###", "2": "###,..#,###,#..,###", "3": "###,..#,###,..#,###",
    "4": "#.#,#.#,###,..#,..#", "5": "###,#..,###,..#,###", "6": "###,#..,###,#.#,###", "7": "###,..#,..#,.#.,.#.",
    "8": "###,#.#,###,#.#,###", "9": "###,#.#,###,..#,###", "A": ".#.,#.#,###,#.#,#.#", "B": "##.,#.#,##.,#.#,##.",
    "C": "###,#..,#..,#..,###", "D": "##.,#.#,#.#,#.#,##.", "E": "###,#..,##.,#..,###", "F": "###,#..,##.,#..,#..",
    "G": "###,#..,#.#,#.#,###", "H": "#.#,#.#,###,#.#,#.#", "I": "###,.#.,.#.,.#.,###", "K": "#.#,#.#,##.,#.#,#.#",
    "L": "#..,#..,#..,#..,###", "M": "#.#,###,###,#.#,#.#", "N": "##.,#.#,#.#,#.#,#.#", "O": "###,#.#,#.#,#.#,###",
    "P": "###,#.#,###,#..,#..", "R": "##.,#.#,##.,#.#,#.#", "S": "###,#..,###,..#,###", "T": "###,.#.,.#.,.#.,.#.",
    "U": "#.#,#.#,#.#,#.#,###", "W": "#.#,#.#,###,###,#.#", "Y": "#.#,#.#,.#.,.#.,.#.", "_": "...,...,...,...,###",
    "=": "...,###,...,###,...", ":": "...,.#.,...,.#.,...", "-": "...,...,###,...,...", " ": "...,...,...,...,...",
    "/": "..#,..#,.#.,#..,#..",
}
LABEL_COLORS = {"none": (150, 150, 150), "pause": (240, 200, 30), "back_and_forth": (220, 60, 220),
                "retry": (230, 40, 40), "slow": (40, 200, 230)}


def draw_text(canvas, x, y, text, color, scale=2):
    for ch in text.upper():
        rows = FONT.get(ch, FONT[" "]).split(",")
        for r, line in enumerate(rows):
            for c, px in enumerate(line):
                if px == "#":
                    canvas[y + r * scale:y + (r + 1) * scale, x + c * scale:x + (c + 1) * scale] = color
        x += 4 * scale


def write_png(path: str, rgb: np.ndarray) -> None:
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[r].tobytes() for r in range(h))

    def chunk(tag, payload):
        return struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", zlib.crc32(tag + payload) & 0xFFFFFFFF)

    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                 + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def sheet_frames(labels: list, count: int = 16) -> list:
    """Frames around every defect run (before, first, middle, last, after), filled up evenly."""
    n = len(labels)
    want = []
    for _, s, e in label_runs(labels):
        want += [s - 1, s, (s + e) // 2, e - 1, e]
    want = sorted({min(max(t, 0), n - 1) for t in want})
    if len(want) > count:
        want = [want[int(round(i))] for i in np.linspace(0, len(want) - 1, count)]
    fill = [int(t) for t in np.linspace(0, n - 1, count).round()]
    while len(want) < count and fill:  # the evenly spaced frame farthest from those already picked
        best = max(fill, key=lambda t: min(abs(t - w) for w in want) if want else n)
        fill.remove(best)
        if best not in want:
            want.append(best)
    return sorted(want)


def write_contact_sheet(path: str, name: str, images: np.ndarray, labels: list, frames=None, scale=2) -> list:
    frames = sheet_frames(labels) if frames is None else frames
    h, w = images.shape[1] * scale, images.shape[2] * scale
    cols = 4
    rows = (len(frames) + cols - 1) // cols
    bar, pad, title = 14, 4, 16
    canvas = np.full((title + rows * (h + bar + pad) + pad, cols * (w + pad) + pad, 3), 25, np.uint8)
    draw_text(canvas, pad, 3, f"{name} ({len(labels)} frames)", (230, 230, 230))
    for j, t in enumerate(frames):
        r, c = divmod(j, cols)
        y0, x0 = title + pad + r * (h + bar + pad), pad + c * (w + pad)
        color = LABEL_COLORS[labels[t]]
        canvas[y0 - 2:y0 + h + bar, x0 - 2:x0 + w + 2] = color
        canvas[y0:y0 + h, x0:x0 + w] = images[t].repeat(scale, 0).repeat(scale, 1)
        canvas[y0 + h:y0 + h + bar, x0:x0 + w] = 0
        draw_text(canvas, x0 + 2, y0 + h + 2, f"{t} {labels[t]}", color)
    write_png(path, canvas)
    return frames


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def int_range(text: str):
    lo, _, hi = text.partition(",")
    lo, hi = int(lo), int(hi or lo)
    if lo < 1 or hi < lo:
        raise argparse.ArgumentTypeError(f"want LO,HI with 1 <= LO <= HI, got {text!r}")
    return (lo, hi)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output .hdf5 (overwritten)")
    p.add_argument("--labels", required=True, help="output labels .parquet (episode, frame, label)")
    p.add_argument("--demos", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--image-size", type=int, default=84, help="square agentview_image side (pixels)")
    p.add_argument("--defect-rate", type=float, default=0.5, help="fraction of demos with at least one defect")
    p.add_argument("--compress", choices=["gzip", "none"], default="gzip", help="filter for obs/* (gzip level 4)")
    p.add_argument("--min-len", type=int, default=100, help="shortest steady demo (frames, before defects)")
    p.add_argument("--max-len", type=int, default=200, help="longest steady demo (frames, before defects)")
    p.add_argument("--pace", choices=["per-demo", "common"], default="per-demo",
                   help="per-demo: each steady demo's length is drawn from --min-len..--max-len whatever its "
                        "path, so demos of similar paths differ in speed up to 2x (an unlabelled pace spread "
                        "across demonstrators); common: one pace for every demo, lengths follow the paths")
    p.add_argument("--defect-types", default=",".join(DEFECT_TYPES),
                   help="comma-separated subset of " + ",".join(DEFECT_TYPES))
    p.add_argument("--max-defects", type=int, default=2, help="defects per defective demo, at most")
    p.add_argument("--extra-defect-prob", type=float, default=0.35,
                   help="chance of each defect beyond the first, up to --max-defects")
    p.add_argument("--pause-len", type=int_range, default=(15, 40), help="static transitions of a pause: LO,HI")
    p.add_argument("--back-len", type=int_range, default=(10, 30), help="backward frames of a back_and_forth: LO,HI")
    p.add_argument("--slow-len", type=int_range, default=(24, 60), help="slowed transitions of a slow stretch: LO,HI")
    p.add_argument("--slow-factor", type=float, default=3.0, help="a slow stretch runs at 1/F of the speed")
    p.add_argument("--image-noise", type=float, default=0.0,
                   help="per-frame Gaussian sensor noise, sigma in grey levels (default 0; 1 makes the file ~7x larger)")
    p.add_argument("--contact-sheet", help="also write a PNG of 16 labelled frames of one defective demo")
    p.add_argument("--sheet-demo", help="demo for --contact-sheet (default: the one with most defect types)")
    args = p.parse_args(argv)
    args.defect_types = [t for t in args.defect_types.split(",") if t]
    bad = [t for t in args.defect_types if t not in DEFECT_TYPES]
    if bad or not args.defect_types:
        p.error(f"--defect-types: unknown {bad}; choose from {','.join(DEFECT_TYPES)}")
    if args.demos < 1 or not 0 <= args.defect_rate <= 1 or args.min_len < 60 or args.max_len < args.min_len:
        p.error("need --demos >= 1, 0 <= --defect-rate <= 1, 60 <= --min-len <= --max-len")
    if args.image_size < 16 or args.slow_factor <= 1 or args.max_defects < 1:
        p.error("need --image-size >= 16, --slow-factor > 1, --max-defects >= 1")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    t0 = time.monotonic()
    demos, total, per_demo, defects = generate(args)
    counts = {lab: 0 for lab in LABELS}
    for _, labs, _ in per_demo:
        for lab in labs:
            counts[lab] += 1
    n_def = {lab: sum(1 for d in defects if d["label"] == lab) for lab in DEFECT_TYPES}
    bad_demos = len({d["episode"] for d in defects})
    size = os.path.getsize(args.out)
    print(json.dumps({"out": args.out, "labels": args.labels, "demos": demos, "defective_demos": bad_demos,
                      "frames": total, "defects": n_def, "frames_per_label": counts, "bytes": size,
                      "seconds": round(time.monotonic() - t0, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
