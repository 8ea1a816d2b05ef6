#!/usr/bin/env python3
"""Scripted demonstrations with injected defects, written as robomimic HDF5; labels beside it.

    demos.py --task Lift --demos 100 --out lift.hdf5 --labels lift_labels.json [--workers 2]

Half the demos (--defect-rate) carry one or two defects (pause, back-and-forth, failed grasp and
retry, slowed motion; bench/policy/sim.py). The file holds what a robomimic dataset holds (actions,
states, rewards, dones, obs/{agentview_image 84x84, robot0_eef_pos, robot0_eef_quat,
robot0_gripper_qpos, object}, mask/train, env_args); which frames are defects is written only to
the labels JSON, so nothing downstream can see it. The camera is rendered once here (software
rendering is most of the cost) and never again.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from multiprocessing import Pool

import h5py
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sim  # noqa: E402

_ENV = {}


def plan_defects(seed: int, demos: int, rate: float) -> list[list[str]]:
    """Defect kinds per demo: round(rate * demos) demos, kinds round-robin, a second one for a third."""
    rng = np.random.default_rng(seed)
    bad = sorted(rng.permutation(demos)[: int(round(rate * demos))].tolist())
    plan, k = [[] for _ in range(demos)], 0
    order = [sim.DEFECTS[i] for i in rng.permutation(len(sim.DEFECTS))]
    for n, i in enumerate(bad):
        count = 2 if n % 3 == 2 else 1
        for _ in range(count):
            plan[i].append(order[k % len(order)])
            k += 1
    return plan


def one_demo(job):
    task, index, kinds, seed, camera = job
    key = (task, camera)
    if key not in _ENV:
        _ENV[key] = sim.make_env(task, camera)
    env = _ENV[key]
    for attempt in range(5):
        rng = np.random.default_rng([seed, index, attempt])
        defects = sim.choose_defects(rng, task, kinds)
        demo = sim.run_expert(env, task, start=1000 * (attempt + 1) + index, defects=defects, rng=rng)
        if demo.success:
            break
    return index, attempt, demo, env.sim.model.get_xml() if index == 0 else None


def env_args(task: str, camera: bool) -> str:
    return json.dumps({
        "env_name": task,
        "type": 1,
        "env_version": "1.5.2",
        "env_kwargs": {
            "robots": ["Panda"], "controller_configs": "default_panda (BASIC, arm OSC_POSE, delta, base frame)",
            "has_renderer": False, "has_offscreen_renderer": camera, "use_camera_obs": camera,
            "use_object_obs": True, "camera_names": [sim.CAMERA] if camera else [],
            "camera_heights": sim.IMAGE_SIZE, "camera_widths": sim.IMAGE_SIZE,
            "control_freq": sim.CONTROL_FREQ, "reward_shaping": False, "ignore_done": True,
        },
    }, indent=4)


def write(path: str, task: str, demos: list, camera: bool, xml: str) -> None:
    tmp = path + ".tmp"
    with h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, demo in enumerate(demos):
            g = data.create_group(f"demo_{i}")
            n = len(demo.actions)
            g.attrs["num_samples"] = np.int64(n)
            g.attrs["model_file"] = xml
            g.create_dataset("actions", data=np.asarray(demo.actions))
            g.create_dataset("states", data=np.asarray(demo.states))
            g.create_dataset("rewards", data=np.asarray(demo.rewards))
            dones = np.zeros(n, dtype=np.int64)
            dones[-1] = 1
            g.create_dataset("dones", data=dones)
            for k in demo.obs[0]:
                arr = np.stack([o[k] for o in demo.obs[:n]])
                kw = {"compression": "gzip"} if k.endswith("_image") else {}
                g.create_dataset(f"obs/{k}", data=arr, **kw)
            total += n
        data.attrs["total"] = np.int64(total)
        data.attrs["env_args"] = env_args(task, camera)
        f.create_dataset("mask/train", data=np.array([f"demo_{i}" for i in range(len(demos))], dtype="S"))
    os.replace(tmp, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", choices=sorted(sim.PLANS), required=True)
    ap.add_argument("--demos", type=int, default=100)
    ap.add_argument("--defect-rate", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-camera", action="store_true", help="skip the agentview camera (tests)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--labels", required=True)
    args = ap.parse_args(argv)
    camera = not args.no_camera
    plan = plan_defects(args.seed, args.demos, args.defect_rate)
    jobs = [(args.task, i, plan[i], args.seed, camera) for i in range(args.demos)]
    t0 = time.time()
    if args.workers > 1:
        with Pool(args.workers) as pool:
            results = sorted(pool.imap_unordered(one_demo, jobs), key=lambda r: r[0])
    else:
        results = [one_demo(j) for j in jobs]
    demos = [r[2] for r in results]
    failed = [r[0] for r in results if not r[2].success]
    if failed:
        raise SystemExit(f"the {args.task} expert failed demos {failed} after 5 start states each")
    xml = next(r[3] for r in results if r[3] is not None)
    write(args.out, args.task, demos, camera, xml)
    labels = {
        f"demo_{i}": {
            "labels": d.labels,
            "defects": [{"kind": x.kind, "phase": x.phase, "start": x.start, "end": x.end} for x in d.defects],
            "retried_start_states": results[i][1],
        }
        for i, d in enumerate(demos)
    }
    frames = sum(len(d.labels) for d in demos)
    defect_frames = sum(sum(lab != "none" for lab in d.labels) for d in demos)
    meta = {"task": args.task, "demos": args.demos, "frames": frames, "defect_frames": defect_frames,
            "defect_share": defect_frames / frames, "seconds": round(time.time() - t0, 1),
            "expert_retries": sum(r[1] for r in results), "label_rule": "frame t describes transition t -> t+1"}
    with open(args.labels, "w") as f:
        json.dump({"meta": meta, "demos": labels}, f)
    print(json.dumps(meta))


if __name__ == "__main__":
    main()
