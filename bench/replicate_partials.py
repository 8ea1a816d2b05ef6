"""The shards' partial results of a dataset repeated R times (`merge` of R copies, demos
renumbered demo_0 ... in order), made from the partial results of one copy: the map step
computes each episode from that episode alone, so the repeated dataset's partial results are
the one copy's rows with the keys shifted. Used by bench/run_shard_bench.sh to measure the
reduce step at 10x without scoring 10x the episodes again.

Usage: python replicate_partials.py PARTIALS_DIR REPEATS SHARDS OUT_DIR [SETTING=VALUE ...]

SETTING=VALUE (a JSON value) changes a scoring setting the header records, for a reduce-step
setting the map step does not use (kmeans_points_per_centroid: the features are the same).
"""
import glob
import json
import os
import sys

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

src, repeats, shards, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
overrides = dict((k, json.loads(v)) for k, v in (a.split("=", 1) for a in sys.argv[5:]))
files = sorted(glob.glob(os.path.join(src, "*.parquet")))
tables = [pq.read_table(f) for f in files]
headers = [json.loads(t.schema.metadata[b"scizor.partial"]) for t in tables]
order = sorted(range(len(files)), key=lambda i: headers[i]["first_episode"])
one = pa.concat_tables([tables[i] for i in order])
n = headers[0]["dataset_episodes"]
index = {f"demo_{i}": i for i in range(n)}
keys = one.column("episode").to_pylist()
local = pa.array([index[k] for k in keys], pa.int64())
os.makedirs(out, exist_ok=True)
total = n * repeats
for k in range(shards):
    lo, hi = k * total // shards, (k + 1) * total // shards
    parts = []
    for r in range(repeats):
        base = r * n
        if base + n <= lo or base >= hi:
            continue
        ep = pc.add(local, base)
        mask = pc.and_(pc.greater_equal(ep, lo), pc.less(ep, hi))
        part = one.filter(mask)
        names = pa.array([f"demo_{i}" for i in pc.filter(ep, mask).to_pylist()])
        parts.append(part.set_column(0, "episode", names))
    table = pa.concat_tables(parts)
    header = dict(headers[0], shard={"index": k, "count": shards}, dataset_episodes=total, first_episode=lo, end_episode=hi)
    header["settings"] = dict(header["settings"], **overrides)
    meta = dict(one.schema.metadata)
    meta[b"scizor.partial"] = json.dumps(header).encode()
    pq.write_table(table.replace_schema_metadata(meta), os.path.join(out, f"part-{k}.parquet"))
print(json.dumps({"episodes": total, "shards": shards, "rows": sum(pq.read_metadata(os.path.join(out, f"part-{k}.parquet")).num_rows for k in range(shards))}))
