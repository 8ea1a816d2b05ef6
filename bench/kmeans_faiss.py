#!/usr/bin/env python3
"""The faiss counterpart of examples/kmeans_bench.rs, for bench/run_kmeans_bench.sh.

Spherical k-means with faiss.Kmeans(d, k, niter, seed, spherical=True) (faiss seeds with a random
sample of k points, not k-means++; recent faiss stops before niter once the objective stops
changing, and iterations_run reports what it ran), the final assignment by
searching the trained centroids, then every point's largest cosine to the members of its cluster
that come before it in a seeded shuffled order (numpy Gram matrix per cluster, strictly lower
triangle; 0 for a cluster's first member, NaN for a singleton), as the SCIZOR reference's
semdedup.py does. Prints one JSON line with the same fields as the Rust example.

Usage: kmeans_faiss.py DATA.npy [--k 1000] [--iterations 20] [--seed 1234]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import faiss
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--k", type=int, default=1000)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1234)
    a = ap.parse_args()

    t = time.perf_counter()
    x = np.ascontiguousarray(np.load(a.data), dtype=np.float32)
    load_s = time.perf_counter() - t
    n, d = x.shape

    t = time.perf_counter()
    km = faiss.Kmeans(d, a.k, niter=a.iterations, seed=a.seed, spherical=True)
    km.train(x)
    train_s = time.perf_counter() - t
    _, assign = km.index.search(x, 1)
    assign = assign[:, 0]
    kmeans_s = time.perf_counter() - t
    iterations_run = len(km.iteration_stats)

    t = time.perf_counter()
    max_sim = np.full(n, np.nan)
    rng = np.random.default_rng(a.seed)
    order = np.argsort(assign, kind="stable")
    bounds = np.searchsorted(assign[order], np.arange(a.k + 1))
    for c in range(a.k):
        members = order[bounds[c] : bounds[c + 1]].copy()
        m = members.size
        if m < 2:
            continue  # empty, or a singleton: NaN
        rng.shuffle(members)
        xc = x[members]
        g = xc @ xc.T
        g[np.triu_indices(m)] = -np.inf  # only earlier members
        best = g.max(axis=1)
        best[0] = 0.0
        max_sim[members] = np.maximum(best, 0.0)
    maxsim_s = time.perf_counter() - t

    centroids = km.centroids
    objective = float(np.einsum("ij,ij->i", x, centroids[assign], dtype=np.float64).mean())
    sizes = np.bincount(assign, minlength=a.k)
    finite = max_sim[~np.isnan(max_sim)]
    print(json.dumps({
        "tool": f"faiss {faiss.__version__}", "n": n, "d": d, "k": a.k, "iterations": a.iterations, "seed": a.seed,
        "threads": faiss.omp_get_max_threads(), "load_s": round(load_s, 3), "kmeans_s": round(kmeans_s, 3), "train_s": round(train_s, 3),
        "iterations_run": iterations_run, "s_per_iteration": round(train_s / max(iterations_run, 1), 3),
        "maxsim_s": round(maxsim_s, 3), "compute_s": round(kmeans_s + maxsim_s, 3), "objective": round(objective, 6),
        "empty_clusters": int((sizes == 0).sum()), "singletons": int((sizes == 1).sum()),
        "mean_max_sim": round(float(finite.mean()), 6) if finite.size else None,
        "max_sim_gt_0.99": int((finite > 0.99).sum()), "max_sim_gt_0.95": int((finite > 0.95).sum()),
    }))


if __name__ == "__main__":
    main()
