"""Writes a sidecar score table for any dataset from its `info --json`: every frame of every
episode gets a suboptimality score, and every 8-frame dedup chunk a similarity, drawn from a
seeded generator, so the decision tests have scores on formats that carry none.

usage: make_scores.py INFO_JSON OUT_PARQUET SEED
"""
import json
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

info = json.load(open(sys.argv[1]))
rng = np.random.default_rng(int(sys.argv[3]))
episode, frame, subop, chunk, sim = [], [], [], [], []
next_chunk = 0
for key, n in zip(info["episode_keys"], info["episode_lengths"]):
    chunks = max(1, -(-n // 8))
    sims = rng.uniform(0.5, 1.0, chunks)
    for t in range(n):
        episode.append(key)
        frame.append(t)
        subop.append(float(rng.uniform(0.0, 1.0)))
        chunk.append(next_chunk + t // 8)
        sim.append(float(sims[t // 8]))
    next_chunk += chunks
table = pa.table({
    "episode": pa.array(episode, pa.string()),
    "frame": pa.array(frame, pa.int64()),
    "subop_score": pa.array(subop, pa.float64()),
    "dedup_chunk": pa.array(chunk, pa.int64()),
    "dedup_max_sim": pa.array(sim, pa.float64()),
})
pq.write_table(table, sys.argv[2])
