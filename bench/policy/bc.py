"""Behaviour cloning on robomimic HDF5 files, the same recipe for every arm of the policy benchmark.

Why our own loop: robomimic 0.3.0's trainer builds its environments through robosuite 1.4's
controller API, which robosuite 1.5 replaced (composite controllers), so its rollouts cannot run
against the simulator this benchmark pins. The recipe follows robomimic's low-dim BC config where
it matters for the comparison (an MLP actor on the concatenated low-dim observations, L2 loss on
the 7-D OSC_POSE action, Adam, every written (obs, action) step one training sample, as its
`SequenceDataset` with history 1 and horizon 1 reads a file) and is smaller where a CPU needs it:
2 x 256 hidden units (robomimic: 2 x 1024) and 20,000 steps of batch 256 (robomimic: 2000 epochs
of 100), which the feasibility run found enough for 88-96% success on clean Lift demos.

Two trainers implement it: torch (the benchmark) and numpy (the suite's smoke test, where torch
is absent). Both normalise observations with the training set's mean and standard deviation.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import h5py
import numpy as np

HIDDEN = 256
STEPS = 20_000
BATCH = 256
LR = 1e-3


@dataclass
class Dataset:
    obs: np.ndarray  # (N, D) float32
    actions: np.ndarray  # (N, 7) float32
    episodes: int


def load(path: str, obs_keys: list[str]) -> Dataset:
    """Every written step of every demo: what robomimic's stock loader trains on."""
    obs, acts, n = [], [], 0
    with h5py.File(path, "r") as f:
        for name in f["data"]:
            g = f["data"][name]
            parts = [np.asarray(g["obs"][k], dtype=np.float32).reshape(len(g["actions"]), -1) for k in obs_keys]
            obs.append(np.concatenate(parts, axis=1))
            acts.append(np.asarray(g["actions"], dtype=np.float32))
            n += 1
    return Dataset(np.concatenate(obs), np.concatenate(acts), n)


class Normaliser:
    def __init__(self, obs: np.ndarray):
        self.mean = obs.mean(axis=0)
        self.std = obs.std(axis=0) + 1e-6

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return ((obs - self.mean) / self.std).astype(np.float32)


class TorchPolicy:
    def __init__(self, data: Dataset, seed: int, steps: int = STEPS, threads: int = 1):
        import torch

        torch.set_num_threads(threads)
        torch.manual_seed(seed)
        self.torch = torch
        self.norm = Normaliser(data.obs)
        d, a = data.obs.shape[1], data.actions.shape[1]
        self.net = torch.nn.Sequential(
            torch.nn.Linear(d, HIDDEN), torch.nn.ReLU(),
            torch.nn.Linear(HIDDEN, HIDDEN), torch.nn.ReLU(),
            torch.nn.Linear(HIDDEN, a))
        x = torch.from_numpy(self.norm(data.obs))
        y = torch.from_numpy(data.actions)
        opt = torch.optim.Adam(self.net.parameters(), lr=LR)
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            idx = torch.from_numpy(rng.integers(0, len(x), BATCH))
            loss = ((self.net(x[idx]) - y[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        self.net.eval()

    def act(self, obs: np.ndarray) -> np.ndarray:
        with self.torch.no_grad():
            out = self.net(self.torch.from_numpy(self.norm(obs[None])))
        return np.clip(out.numpy()[0], -1.0, 1.0)


class NumpyPolicy:
    """The same MLP and Adam in numpy, for machines without torch (the suite's smoke test)."""

    def __init__(self, data: Dataset, seed: int, steps: int = STEPS):
        rng = np.random.default_rng(seed)
        self.norm = Normaliser(data.obs)
        sizes = [data.obs.shape[1], HIDDEN, HIDDEN, data.actions.shape[1]]
        # torch.nn.Linear's default init: uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)).
        self.params = []
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / np.sqrt(fan_in)
            self.params += [rng.uniform(-bound, bound, (fan_in, fan_out)).astype(np.float32),
                            rng.uniform(-bound, bound, fan_out).astype(np.float32)]
        m = [np.zeros_like(p) for p in self.params]
        v = [np.zeros_like(p) for p in self.params]
        x_all, y_all = self.norm(data.obs), data.actions
        b1, b2, eps = 0.9, 0.999, 1e-8
        for step in range(1, steps + 1):
            idx = rng.integers(0, len(x_all), BATCH)
            grads = self._grads(x_all[idx], y_all[idx])
            for i, g in enumerate(grads):
                m[i] = b1 * m[i] + (1 - b1) * g
                v[i] = b2 * v[i] + (1 - b2) * g * g
                mhat = m[i] / (1 - b1 ** step)
                vhat = v[i] / (1 - b2 ** step)
                self.params[i] -= LR * mhat / (np.sqrt(vhat) + eps)

    def _forward(self, x):
        w1, b1, w2, b2, w3, b3 = self.params
        h1 = np.maximum(x @ w1 + b1, 0)
        h2 = np.maximum(h1 @ w2 + b2, 0)
        return h1, h2, h2 @ w3 + b3

    def _grads(self, x, y):
        w1, _, w2, _, w3, _ = self.params
        h1, h2, out = self._forward(x)
        d_out = 2.0 * (out - y) / out.size
        d_h2 = (d_out @ w3.T) * (h2 > 0)
        d_h1 = (d_h2 @ w2.T) * (h1 > 0)
        return [x.T @ d_h1, d_h1.sum(0), h1.T @ d_h2, d_h2.sum(0), h2.T @ d_out, d_out.sum(0)]

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self._forward(self.norm(obs[None]))[2][0], -1.0, 1.0)


def train(data: Dataset, seed: int, trainer: str, steps: int, threads: int = 1):
    if trainer == "torch":
        return TorchPolicy(data, seed, steps, threads)
    if trainer == "numpy":
        return NumpyPolicy(data, seed, steps)
    raise SystemExit(f"unknown trainer {trainer!r} (torch or numpy)")


def trainer_available(name: str) -> str:
    """`auto` picks torch where it imports, numpy otherwise."""
    if name != "auto":
        return name
    try:
        import torch  # noqa: F401
        return "torch"
    except ImportError:
        return "numpy"


def describe(trainer: str, steps: int) -> str:
    return json.dumps({"trainer": trainer, "hidden": [HIDDEN, HIDDEN], "steps": steps, "batch": BATCH, "lr": LR,
                       "loss": "L2", "optimizer": "Adam"})
