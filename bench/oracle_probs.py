#!/usr/bin/env python3
"""Probabilities of a perfect progress model for the defect benchmark: for frame i, the true
task progress gained between frame i and its goal frame min(i + W, L - 1), expressed as the
two-hot bin distribution whose expectation is that progress's bin coordinate.

Scoring them (`score --probs`) gives the upper bound the default pipeline could reach on
bench/generate_defects.py data: what SCIZOR's scoring and thresholds do with a flawless model.

    oracle_probs.py LABELS.parquet OUT.parquet
"""
import json
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

FPS, WINDOW = 20, 40
BINS = [0, 0.5, 1, 2, 5, 10000]


def bin_coordinate(seconds):
    k = max(i for i in range(5) if BINS[i] <= seconds) if seconds >= 0 else 0
    return min(max((seconds - BINS[k]) / (BINS[k + 1] - BINS[k]) + k - 0.5, 0), 4)


def main():
    labels = pq.read_table(sys.argv[1])
    nominal = json.loads(labels.schema.metadata[b"scizor.bench"])["nominal_length"]
    episodes = labels.column("episode").to_pylist()
    progress = labels.column("progress").to_numpy()
    rows_e, rows_f, rows_p = [], [], []
    start = 0
    while start < len(episodes):
        name, end = episodes[start], start
        while end < len(episodes) and episodes[end] == name:
            end += 1
        frames = progress[start:end] * nominal[name]
        length = end - start
        for i in range(length):
            j = min(i + WINDOW, length - 1)
            g = bin_coordinate(max(frames[j] - frames[i], 0) / FPS)
            lo = int(np.floor(g))
            p = [0.0] * 5
            p[lo] += 1 - (g - lo)
            if g > lo:
                p[lo + 1] += g - lo
            rows_e.append(name)
            rows_f.append(i)
            rows_p.append(p)
        start = end
    pq.write_table(pa.table({"episode": rows_e, "frame": pa.array(rows_f, pa.int64()),
                             "probs": pa.array(rows_p, pa.list_(pa.float64()))}), sys.argv[2])


if __name__ == "__main__":
    main()
