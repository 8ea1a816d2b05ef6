#!/usr/bin/env python3
"""Independent check of prune's removal decisions, written with numpy from the SCIZOR
reference semantics (../shared/reference/scizor-method.md §5-6), not from our Rust code.

Computes which source frames should stay training samples, reads which ones a pruned
output actually marks as samples (scizor_source_demo / _start / _end + scizor_sample_mask,
or scizor_sample_mask alone for --mode mask outputs), and compares. Exit 1 on a mismatch.

    expected_removal.py SRC OUT [--sidecar FILE] [--subop-remove F | --subop-threshold X]
                        [--dedup-remove F | --dedup-threshold X] [--alpha A] [--fps 20]
"""
import argparse
import json
import sys

import h5py
import numpy as np


def demo_names(f):
    return sorted((k for k in f["data"].keys()), key=lambda k: int(k[5:]))


def in_file_scores(f):
    subop, chunks = {}, []
    for name in demo_names(f):
        g = f["data"][name]
        if "subop_score" in g:
            subop[name] = np.asarray(g["subop_score"][()], dtype=np.float64)
        if "max_sim" in g:
            for sim, (s, e) in zip(g["max_sim"][()], g["max_sim_idx"][()]):
                chunks.append((name, int(s), int(e), float(sim)))
    return subop, chunks


def sidecar_scores(path, lengths, fps):
    import pyarrow.parquet as pq

    table = pq.read_table(path).to_pydict()
    subop, chunks = {}, []
    by_demo = {}
    for i, ep in enumerate(table["episode"]):
        by_demo.setdefault(ep, []).append(i)
    width = int(2.0 * fps)
    for name, rows in by_demo.items():
        order = sorted(rows, key=lambda r: table["frame"][r])
        if "subop_score" in table:
            subop[name] = np.array([table["subop_score"][r] for r in order], dtype=np.float64)
        if "dedup_max_sim" in table:
            sims = np.array([np.nan if table["dedup_max_sim"][r] is None else table["dedup_max_sim"][r] for r in order])
            for s in range(0, lengths[name], width):
                e = min(s + width, lengths[name])
                part = sims[s:e]
                value = np.nan if np.all(np.isnan(part)) else float(np.nanmax(part))
                chunks.append((name, s, e, value))
    return subop, chunks


def expected_removed(lengths, subop, chunks, args):
    removed = {name: np.zeros(n, dtype=bool) for name, n in lengths.items()}
    mixed = {k: args.alpha * v.mean() + (1 - args.alpha) * v for k, v in subop.items()}
    if mixed and (args.subop_threshold is not None or args.subop_remove is not None):
        if args.subop_threshold is not None:
            thr = args.subop_threshold
        else:
            thr = np.percentile(np.concatenate(list(mixed.values())), 100 * (1 - args.subop_remove))
        for k, m in mixed.items():
            removed[k] |= m > thr
    if chunks and (args.dedup_threshold is not None or args.dedup_remove is not None):
        sims = np.nan_to_num(np.array([c[3] for c in chunks]), nan=0.0)
        if args.dedup_threshold is not None:
            flags = sims > args.dedup_threshold
        else:
            order = np.argsort(sims, kind="stable")
            keep = int((1 - args.dedup_remove) * len(sims) + 1e-9)
            flags = np.zeros(len(sims), dtype=bool)
            flags[order[keep:]] = True
        for (name, s, e, _), flag in zip(chunks, flags):
            if flag:
                removed[name][s:e] = True
    return removed


def actual_samples(out):
    samples = {}
    for name in out["data"].keys():
        g = out["data"][name]
        mask = g["scizor_sample_mask"][()]
        if "scizor_source_demo" in g.attrs:
            src = g.attrs["scizor_source_demo"]
            src = src.decode() if isinstance(src, bytes) else str(src)
            start = int(g.attrs["scizor_source_start"])
        else:
            src, start = name, 0
        for t in np.nonzero(mask)[0]:
            samples.setdefault(src, set()).add(start + int(t))
    return samples


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("src")
    p.add_argument("out")
    p.add_argument("--sidecar")
    p.add_argument("--subop-remove", type=float)
    p.add_argument("--subop-threshold", type=float)
    p.add_argument("--dedup-remove", type=float)
    p.add_argument("--dedup-threshold", type=float)
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--fps", type=float, default=20.0)
    args = p.parse_args()
    with h5py.File(args.src, "r") as src, h5py.File(args.out, "r") as out:
        lengths = {k: int(src["data"][k].attrs["num_samples"]) for k in demo_names(src)}
        if args.sidecar:
            subop, chunks = sidecar_scores(args.sidecar, lengths, args.fps)
        else:
            subop, chunks = in_file_scores(src)
        removed = expected_removed(lengths, subop, chunks, args)
        expected = {k: set(np.nonzero(~r)[0].tolist()) for k, r in removed.items()}
        actual = actual_samples(out)
    problems = []
    for name in lengths:
        e, a = expected[name], actual.get(name, set())
        if e != a:
            problems.append(f"{name}: expected {len(e)} samples, got {len(a)}; "
                            f"missing {sorted(e - a)[:10]}, extra {sorted(a - e)[:10]}")
    kept = sum(len(v) for v in expected.values())
    print(json.dumps({"expected_kept": kept, "actual_kept": sum(len(v) for v in actual.values()),
                      "transitions": sum(lengths.values()), "problems": problems}))
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
