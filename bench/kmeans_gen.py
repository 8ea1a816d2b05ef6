#!/usr/bin/env python3
"""Writes clustered float32 unit vectors as a .npy matrix for bench/run_kmeans_bench.sh.

Rows are normalize(centre + noise * g / sqrt(d)) around --centres random unit centres (so the
cosine to the centre is about 1 / sqrt(1 + noise^2)), and a --copies fraction of rows are
near-copies of an earlier row (that row plus 0.01-scale noise, renormalised), the kind of
duplicate state-action dedup is there to find. Written in blocks through a memory map, so memory
stays at a block.

Usage: kmeans_gen.py OUT.npy [--n 200000] [--d 1024] [--centres 3000] [--noise 0.8] [--copies 0.05] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--d", type=int, default=1024)
    ap.add_argument("--centres", type=int, default=3000)
    ap.add_argument("--noise", type=float, default=0.8)
    ap.add_argument("--copies", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    centres = rng.standard_normal((a.centres, a.d), dtype=np.float32)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    out = np.lib.format.open_memmap(a.out, mode="w+", dtype="<f4", shape=(a.n, a.d))
    block = 10_000
    for s in range(0, a.n, block):
        e = min(s + block, a.n)
        labels = rng.integers(a.centres, size=e - s)
        x = centres[labels] + (a.noise / np.sqrt(a.d)) * rng.standard_normal((e - s, a.d), dtype=np.float32)
        if s > 0:
            # near-copies of rows written before this block
            copy = np.flatnonzero(rng.random(e - s) < a.copies)
            src = rng.integers(s, size=copy.size)
            x[copy] = np.asarray(out[np.sort(src)])[np.argsort(np.argsort(src))] + (0.01 / np.sqrt(a.d)) * rng.standard_normal((copy.size, a.d), dtype=np.float32)
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        out[s:e] = x
    out.flush()
    print(f"{a.out}: {a.n} x {a.d} float32, {a.centres} centres, noise {a.noise}, copies {a.copies}")


if __name__ == "__main__":
    main()
