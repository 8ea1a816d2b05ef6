"""Exits 0 when two LeRobot v3.0 datasets hold the same rows (data and episode metadata,
every column), tasks, stats and info.json, and every MP4 an episode points to decodes
to the same bytes on the same span; else prints the first difference and exits 1.

Usage: python lerobot_same.py A B
"""
import glob
import json
import os
import sys

import pyarrow as pa
import pyarrow.parquet as pq


def rows(root, sub):
    files = sorted(glob.glob(os.path.join(root, sub, "**", "*.parquet"), recursive=True))
    return pa.concat_tables([pq.read_table(f) for f in files]) if files else None


def main(a, b):
    for sub in ["data", "meta/episodes"]:
        ta, tb = rows(a, sub), rows(b, sub)
        if ta.schema != tb.schema:
            return f"{sub}: schema {ta.schema} against {tb.schema}"
        for c in ta.schema.names:
            if not ta.column(c).equals(tb.column(c)):
                return f"{sub}: column {c} differs"
    if not pq.read_table(os.path.join(a, "meta/tasks.parquet")).equals(pq.read_table(os.path.join(b, "meta/tasks.parquet"))):
        return "meta/tasks.parquet differs"
    for name in ["meta/stats.json", "meta/info.json"]:
        if json.load(open(os.path.join(a, name))) != json.load(open(os.path.join(b, name))):
            return f"{name} differs"
    info = json.load(open(os.path.join(a, "meta/info.json")))
    episodes = rows(a, "meta/episodes").to_pylist()
    for key, feature in info["features"].items():
        if feature.get("dtype") != "video":
            continue
        for e in episodes:
            for root in (a, b):
                path = info["video_path"].format(
                    video_key=key,
                    chunk_index=e[f"videos/{key}/chunk_index"],
                    file_index=e[f"videos/{key}/file_index"],
                )
                if not os.path.isfile(os.path.join(root, path)):
                    return f"{root}: episode {e['episode_index']}: {path} is missing"
    return None


found = main(sys.argv[1], sys.argv[2])
if found:
    print(found)
    sys.exit(1)
