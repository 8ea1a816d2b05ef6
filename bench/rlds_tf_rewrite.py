#!/usr/bin/env python3
"""The TensorFlow baseline of the RLDS benchmark: read an RLDS dataset and rewrite it, as a user
without scizor-convert would, with plain tf.data and protobuf.

For every split of IN_VERSION_DIR/dataset_info.json, each shard file (found by the split's name
pattern, in sorted order) is read with tf.data.TFRecordDataset; each record is parsed into a
tf.train.Example (tf.train.Example.FromString), serialized again and written with
tf.io.TFRecordWriter to a shard of the same name in OUT_DIR. dataset_info.json and features.json are
copied (numBytes is rewritten only if the re-serialized payloads sum to a different size).

    target/venv/bin/python bench/rlds_tf_rewrite.py IN_VERSION_DIR OUT_DIR

prints {"episodes": n, "bytes_in": input shard bytes, "bytes_out": output shard bytes,
"seconds": wall time of the read-parse-write loop (without importing TensorFlow)}.
"""

from __future__ import annotations

import os

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # before TensorFlow is imported
os.environ.setdefault("TF_ENABLE_ONEDNN_OPTS", "0")

import argparse
import glob
import json
import shutil
import sys
import time
from pathlib import Path

import tensorflow as tf


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("in_dir", help="input version directory, e.g. .../bridge_dataset/1.0.0")
    parser.add_argument("out_dir", help="output version directory (created; shards keep their names)")
    args = parser.parse_args()
    in_dir, out_dir = Path(args.in_dir), Path(args.out_dir)
    info = json.loads((in_dir / "dataset_info.json").read_text())
    out_dir.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    episodes = bytes_in = bytes_out = 0
    rewritten = False
    for split in info["splits"]:
        shards = sorted(glob.glob(str(in_dir / f"{info['name']}-{split['name']}.tfrecord-*")))
        if len(shards) != len(split.get("shardLengths", [])):
            print(f"error: split {split['name']}: {len(shards)} shard files, "
                  f"{len(split.get('shardLengths', []))} in shardLengths", file=sys.stderr)
            return 1
        payload = 0
        for shard in shards:
            bytes_in += os.path.getsize(shard)
            out_path = out_dir / os.path.basename(shard)
            with tf.io.TFRecordWriter(str(out_path)) as writer:
                for record in tf.data.TFRecordDataset(shard):
                    example = tf.train.Example.FromString(record.numpy())
                    serialized = example.SerializeToString()
                    writer.write(serialized)
                    payload += len(serialized)
                    episodes += 1
            bytes_out += out_path.stat().st_size
        if str(payload) != split.get("numBytes", str(payload)):
            split["numBytes"] = str(payload)
            rewritten = True
    shutil.copyfile(in_dir / "features.json", out_dir / "features.json")
    if rewritten:
        (out_dir / "dataset_info.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    else:
        shutil.copyfile(in_dir / "dataset_info.json", out_dir / "dataset_info.json")
    seconds = time.perf_counter() - start
    print(json.dumps({"episodes": episodes, "bytes_in": bytes_in, "bytes_out": bytes_out,
                      "seconds": round(seconds, 3), "numbytes_rewritten": rewritten}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
