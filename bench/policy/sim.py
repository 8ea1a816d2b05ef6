"""robosuite environments and scripted experts with seeded, labelled defects.

Why scripted experts: a controlled ground truth. Every demonstration is a state-feedback expert
(100% success when nothing is injected); half of them carry defects whose exact frames we record,
so the benchmark knows which transitions curation should remove.

A frame's label describes its outgoing transition t -> t+1 (robomimic row t is obs_t, action_t),
as bench/generate_defects.py labels its synthetic demos.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

CONTROL_FREQ = 20
CAMERA = "agentview"
IMAGE_SIZE = 84
HORIZON = {"Lift": 150, "Stack": 250}
# The low-dim observations a policy sees, as robomimic's low-dim configs list them.
OBS_KEYS = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]
DEFECTS = ("pause", "back_and_forth", "retry", "slow")
OPERATOR_NOISE = 0.02  # std of the noise on every arm action: demos are not all alike


def make_env(task: str, camera: bool):
    import robosuite

    return robosuite.make(
        task,
        robots="Panda",
        has_renderer=False,
        has_offscreen_renderer=camera,
        use_camera_obs=camera,
        use_object_obs=True,
        camera_names=CAMERA,
        camera_heights=IMAGE_SIZE,
        camera_widths=IMAGE_SIZE,
        control_freq=CONTROL_FREQ,
        horizon=100_000,  # the benchmark bounds episodes itself
        ignore_done=True,
        reward_shaping=False,
        hard_reset=False,
        seed=0,
    )


def reset_to(env, start: int) -> dict:
    """A fixed start state per number: cube poses and robot noise come from the reset's rng."""
    env.rng = np.random.default_rng(10_000 + start)
    env.placement_initializer.rng = env.rng
    return env.reset()


def low_dim(obs: dict) -> np.ndarray:
    return np.concatenate([np.asarray(obs[k if k != "object" else "object-state"], dtype=np.float32).ravel()
                           for k in OBS_KEYS])


def obs_arrays(obs: dict) -> dict:
    out = {k: np.asarray(obs[k if k != "object" else "object-state"], dtype=np.float64) for k in OBS_KEYS}
    if CAMERA + "_image" in obs:
        # robosuite renders bottom-up (OpenGL); store the picture upright.
        out[CAMERA + "_image"] = np.ascontiguousarray(obs[CAMERA + "_image"][::-1])
    return out


def toward(eef: np.ndarray, target: np.ndarray, gain: float = 12.0) -> np.ndarray:
    return np.clip(gain * (target - eef), -1.0, 1.0)


def yaw_of(quat_xyzw: np.ndarray) -> float:
    """Heading of a body's x axis in the table plane."""
    x, y, z, w = quat_xyzw
    return float(np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z)))


def align_action(o: dict, key: str) -> float:
    """OSC rotation about the base z axis (in units of its 0.5 rad a step) that turns the gripper
    to the object's yaw, modulo the cube's 90 degree symmetry."""
    error = yaw_of(o[key]) - yaw_of(o["robot0_eef_quat"])
    error = (error + np.pi / 4) % (np.pi / 2) - np.pi / 4
    return float(np.clip(4.0 * error, -1.0, 1.0))


@dataclass
class Waypoint:
    """Go to `target` (a callable of the observation) with the gripper at `grip`; done within `tol`,
    or after `hold` steps when `target` is None (a grasp or release)."""

    name: str
    target: object
    grip: float
    tol: float = 0.01
    hold: int = 0
    align: str | None = None  # an object's quaternion key: turn the gripper to its yaw (mod 90 deg)


def lift_plan() -> list[Waypoint]:
    return [
        Waypoint("approach", lambda o: o["cube_pos"] + [0, 0, 0.08], -1.0, 0.012),
        Waypoint("descend", lambda o: o["cube_pos"] + [0, 0, -0.005], -1.0, 0.006),
        Waypoint("grasp", None, 1.0, hold=8),
        Waypoint("lift", lambda o: o["cube_pos"] * [1, 1, 0] + [0, 0, 1.05], 1.0, 0.02),
    ]


def stack_plan() -> list[Waypoint]:
    # The gripper turns to cube A's yaw on the way down: with the fingers across a corner they
    # land on the cube's top in about one start state in eight and the grasp misses.
    return [
        Waypoint("approach", lambda o: o["cubeA_pos"] + [0, 0, 0.08], -1.0, 0.012, align="cubeA_quat"),
        Waypoint("descend", lambda o: o["cubeA_pos"] + [0, 0, -0.005], -1.0, 0.006, align="cubeA_quat"),
        Waypoint("grasp", None, 1.0, hold=8),
        Waypoint("lift", lambda o: o["cubeA_pos"] * [1, 1, 0] + [0, 0, 1.0], 1.0, 0.02),
        Waypoint("carry", lambda o: o["cubeB_pos"] + [0, 0, 0.12], 1.0, 0.01),
        Waypoint("lower", lambda o: o["cubeB_pos"] + [0, 0, 0.055], 1.0, 0.006),
        Waypoint("release", None, -1.0, hold=6),
        Waypoint("retreat", lambda o: o["cubeB_pos"] + [0, 0, 0.15], -1.0, 0.02),
    ]


PLANS = {"Lift": lift_plan, "Stack": stack_plan}
# Where each defect may start: phases that move freely (never inside a grasp or a release).
DEFECT_PHASES = {
    "pause": ("approach", "lift", "carry"),
    "back_and_forth": ("approach", "carry"),
    "retry": ("descend",),
    "slow": ("approach", "lift", "carry"),
}


@dataclass
class Defect:
    kind: str
    phase: str
    after: int  # steps into the phase
    length: int
    start: int = -1  # first labelled frame, filled while running
    end: int = -1  # one past the last labelled frame


@dataclass
class Demo:
    obs: list = field(default_factory=list)  # obs_arrays per frame
    actions: list = field(default_factory=list)
    states: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    labels: list = field(default_factory=list)
    success: bool = False
    defects: list = field(default_factory=list)


def choose_defects(rng: np.random.Generator, task: str, kinds: list[str]) -> list[Defect]:
    phases = {w.name for w in PLANS[task]()}
    out, used = [], set()
    for kind in kinds:
        options = [p for p in DEFECT_PHASES[kind] if p in phases and p not in used]
        if not options:
            continue
        phase = options[int(rng.integers(len(options)))]
        used.add(phase)
        length = {"pause": rng.integers(15, 41), "back_and_forth": rng.integers(6, 13),
                  "retry": 0, "slow": rng.integers(24, 49)}[kind]
        after = 1 if kind == "retry" else int(rng.integers(2, 16))
        out.append(Defect(kind, phase, after, int(length)))
    return out


def run_expert(env, task: str, start: int, defects: list[Defect], rng: np.random.Generator,
               max_steps: int | None = None) -> Demo:
    """One demonstration from start state `start`, with `defects` injected at their phases."""
    obs = reset_to(env, start)
    demo = Demo(defects=defects)
    max_steps = max_steps or 3 * HORIZON[task]
    pending = {d.phase: d for d in defects}
    plan = PLANS[task]()
    after_success = 0

    def step(action, label):
        nonlocal obs
        demo.obs.append(obs_arrays(obs))
        demo.states.append(np.asarray(env.sim.get_state().flatten()))
        demo.actions.append(np.asarray(action, dtype=np.float64))
        demo.labels.append(label)
        obs, reward, _, _ = env.step(action)
        demo.rewards.append(float(reward))

    def nominal(wp, o, scale=1.0):
        a = np.zeros(7)
        if wp.target is not None:
            a[:3] = toward(o["robot0_eef_pos"], np.asarray(wp.target(o))) * scale
            a[:3] += rng.normal(0, OPERATOR_NOISE, 3) * scale
            if wp.align:
                a[5] = align_action(o, wp.align) * scale
        a[6] = wp.grip
        return a

    for wp in plan:
        held, k = 0, 0
        phase_start = len(demo.actions)
        while len(demo.actions) < max_steps:
            defect = pending.get(wp.name)
            arrived = wp.target is not None and np.linalg.norm(np.asarray(wp.target(obs)) - obs["robot0_eef_pos"]) < wp.tol
            if defect is not None and (k == defect.after or arrived):
                del pending[wp.name]
                inject(defect, wp, env, task, lambda: obs, step, nominal, rng, len(demo.actions), max_steps)
                defect.end = len(demo.actions)
                phase_start = defect.end  # a pause is not the arm being blocked
            if wp.target is None:
                if held >= wp.hold:
                    break
                held += 1
                step(nominal(wp, obs), "none")
            else:
                if np.linalg.norm(np.asarray(wp.target(obs)) - obs["robot0_eef_pos"]) < wp.tol:
                    break
                if stalled(demo, phase_start):
                    # Blocked short of the target (a finger on the table or the cube): a
                    # teleoperator moves on; creeping on would be an unlabelled pause.
                    break
                step(nominal(wp, obs), "none")
            k += 1
    # A few steady steps after the task is done, as a teleoperator would before stopping.
    last = plan[-1]
    while len(demo.actions) < max_steps and after_success < 5:
        if env._check_success():
            after_success += 1
        step(nominal(last, obs) if last.target is not None else np.r_[np.zeros(6), last.grip], "none")
    demo.obs.append(obs_arrays(obs))  # the state after the last action, for the final success check
    demo.success = bool(env._check_success())
    return demo


STALL_STEPS = 4
STALL_MM = 0.5


def stalled(demo: Demo, phase_start: int) -> bool:
    """The arm moved less than STALL_MM a step over the last STALL_STEPS steps of this phase."""
    if len(demo.actions) - phase_start < STALL_STEPS + 1:
        return False
    recent = np.array([o["robot0_eef_pos"] for o in demo.obs[-STALL_STEPS - 1:]])
    return bool(np.all(np.linalg.norm(np.diff(recent, axis=0), axis=1) < STALL_MM / 1000))


def inject(defect, wp, env, task, current, step, nominal, rng, t0, max_steps):
    """Runs the defect's transitions through `step`, labelling each."""
    defect.start = t0
    kind = defect.kind
    if kind == "pause":
        for _ in range(defect.length):
            a = np.zeros(7)
            a[6] = wp.grip
            step(a, kind)
    elif kind == "slow":
        for _ in range(defect.length):
            step(nominal(wp, current(), scale=1.0 / 3.0), kind)
    elif kind == "back_and_forth":
        turn = current()["robot0_eef_pos"].copy()
        away = -nominal(wp, current())
        away[6] = wp.grip
        for _ in range(defect.length):
            step(away + np.r_[rng.normal(0, OPERATOR_NOISE, 3), np.zeros(4)], kind)
        # Forward again over the same ground: labelled until the arm is back at the turning point.
        for _ in range(4 * defect.length):
            if np.linalg.norm(current()["robot0_eef_pos"] - turn) < 0.01:
                break
            a = np.zeros(7)
            a[:3] = toward(current()["robot0_eef_pos"], turn)
            a[6] = wp.grip
            step(a, kind)
    elif kind == "retry":
        # A failed grasp: down beside the object, close on nothing, open, back up to the
        # pre-grasp pose; the normal descent follows.
        o = current()
        obj = o["cube_pos"] if task == "Lift" else o["cubeA_pos"]
        side = rng.normal(size=2)
        side = 0.05 * side / np.linalg.norm(side)
        above = obj + [0, 0, 0.08]
        beside = obj + [side[0], side[1], 0.0]
        for target, grip, tol in ((above + [side[0], side[1], 0], -1.0, 0.012), (beside, -1.0, 0.008)):
            for _ in range(60):
                if np.linalg.norm(target - current()["robot0_eef_pos"]) < tol:
                    break
                a = np.r_[toward(current()["robot0_eef_pos"], target), 0, 0, 0, grip]
                step(a, kind)
        for grip in (1.0,) * 6 + (-1.0,) * 6:
            step(np.r_[np.zeros(6), grip], kind)
        for _ in range(60):
            if np.linalg.norm(above - current()["robot0_eef_pos"]) < 0.012:
                break
            step(np.r_[toward(current()["robot0_eef_pos"], above), 0, 0, 0, -1.0], kind)
