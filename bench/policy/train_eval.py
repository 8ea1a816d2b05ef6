#!/usr/bin/env python3
"""Train one BC policy on one arm's HDF5 and roll it out from fixed start states.

    train_eval.py --task Lift --data arm.hdf5 --seed 0 --rollouts 50 --out result.json
        [--trainer auto|torch|numpy] [--steps 20000]

Start states 0..rollouts-1 are the same for every arm and seed (sim.reset_to), and none of them is
a start state the demos were recorded from (those are numbered from 1000). A rollout succeeds when
the task's own success check holds at any step within the task's horizon (sim.HORIZON).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bc  # noqa: E402
import sim  # noqa: E402


def rollout(env, policy, task: str, start: int, horizon: int) -> tuple[bool, int]:
    obs = sim.reset_to(env, start)
    for t in range(horizon):
        obs, _, _, _ = env.step(policy.act(sim.low_dim(obs)))
        if env._check_success():
            return True, t + 1
    return False, horizon


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", choices=sorted(sim.PLANS), required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rollouts", type=int, default=50)
    ap.add_argument("--horizon", type=int, default=None)
    ap.add_argument("--trainer", default="auto")
    ap.add_argument("--steps", type=int, default=bc.STEPS)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    trainer = bc.trainer_available(args.trainer)
    data = bc.load(args.data, sim.OBS_KEYS)
    t0 = time.time()
    policy = bc.train(data, args.seed, trainer, args.steps)
    train_s = time.time() - t0
    env = sim.make_env(args.task, camera=False)
    horizon = args.horizon or sim.HORIZON[args.task]
    t0 = time.time()
    outcomes = [rollout(env, policy, args.task, s, horizon) for s in range(args.rollouts)]
    result = {
        "task": args.task, "data": args.data, "seed": args.seed, "trainer": trainer, "steps": args.steps,
        "samples": int(len(data.obs)), "episodes": data.episodes, "rollouts": args.rollouts, "horizon": horizon,
        "successes": int(sum(ok for ok, _ in outcomes)),
        "success_rate": float(np.mean([ok for ok, _ in outcomes])) if outcomes else 0.0,
        "train_s": round(train_s, 1), "eval_s": round(time.time() - t0, 1),
    }
    tmp = args.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(result, f)
    os.replace(tmp, args.out)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
