#!/usr/bin/env python3
"""Builds a big RLDS (TFDS TFRecord) dataset for the RLDS benchmarks by repeating a small one.

Every split of SRC_VERSION_DIR (the Octo debug Bridge set: train and val, 25 episodes each, 3.5 MB)
is repeated --copies times, record by record in source order, and dealt into consecutive runs over
shards of about --shard-mb MB each. The records are the source's serialized tf.train.Example bytes,
framed anew by tf.io.TFRecordWriter (both masked CRC32Cs). dataset_info.json keeps the source's name,
version and other fields, with exact shardLengths and numBytes (the sum of record payloads, without
the 16 bytes of framing each) per split; features.json is copied byte for byte. The result is
OUT_ROOT/<name>/<version>, a data_dir layout `tfds.builder(name, data_dir=OUT_ROOT)` finds.

    target/venv/bin/python bench/make_rlds_bench_data.py SRC_VERSION_DIR OUT_ROOT --copies 72

prints {"out": ..., "splits": {split: {"episodes", "shards", "bytes"}}, "bytes": total file bytes}.
With the default --copies 72 the Octo debug set becomes 2 x 1800 episodes, about 500 MB.
"""

from __future__ import annotations

import os

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # before TensorFlow is imported
os.environ.setdefault("TF_ENABLE_ONEDNN_OPTS", "0")

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

import tensorflow as tf

DEFAULT_TEMPLATE = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"
RECORD_OVERHEAD = 16


def shard_names(template: str, dataset: str, split: str, num_shards: int) -> list[str]:
    """TFDS shard file names: indices zero-padded to max(5, digits of the shard count)."""
    digits = max(len(str(num_shards)), 5)
    names = []
    for index in range(num_shards):
        x, y = f"{index:0{digits}d}", f"{num_shards:0{digits}d}"
        names.append(template.format(DATASET=dataset, SPLIT=split, FILEFORMAT="tfrecord",
                                     SHARD_INDEX=x, NUM_SHARDS=y, SHARD_X_OF_Y=f"{x}-of-{y}"))
    return names


def read_split(version_dir: Path, info: dict, split: dict) -> list[bytes]:
    """The serialized records of one split, shard by shard."""
    template = split.get("filepathTemplate", DEFAULT_TEMPLATE)
    paths = [str(version_dir / n) for n in shard_names(template, info["name"], split["name"], len(split["shardLengths"]))]
    return [record.numpy() for record in tf.data.TFRecordDataset(paths)]


def write_split(out_dir: Path, info: dict, split: dict, records: list[bytes], copies: int,
                shard_bytes: int) -> dict:
    """Writes `copies` repetitions of `records` over shards; returns the split's new SplitInfo dict."""
    total = len(records) * copies
    payload = sum(len(r) for r in records) * copies
    num_shards = max(1, min(total, math.ceil((payload + RECORD_OVERHEAD * total) / shard_bytes)))
    template = split.get("filepathTemplate", DEFAULT_TEMPLATE)
    names = shard_names(template, info["name"], split["name"], num_shards)
    lengths = []
    for shard, name in enumerate(names):
        first, end = shard * total // num_shards, (shard + 1) * total // num_shards
        with tf.io.TFRecordWriter(str(out_dir / name)) as writer:
            for index in range(first, end):
                writer.write(records[index % len(records)])
        lengths.append(end - first)
    new = dict(split)
    new["shardLengths"] = [str(n) for n in lengths]
    new["numBytes"] = str(payload)
    new.pop("numShards", None)  # derived from shardLengths
    return new


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("src", help="source version directory, e.g. .../bridge_dataset/1.0.0")
    parser.add_argument("out_root", help="output data_dir; the dataset lands in OUT_ROOT/<name>/<version>")
    parser.add_argument("--copies", type=int, default=72, help="repetitions of each split (default 72)")
    parser.add_argument("--shard-mb", type=float, default=64, help="target shard size in MB (default 64)")
    args = parser.parse_args()
    if args.copies < 1:
        parser.error("--copies must be at least 1")
    src = Path(args.src)
    info = json.loads((src / "dataset_info.json").read_text())
    if info.get("fileFormat", "tfrecord") != "tfrecord":
        print(f"error: {src}: fileFormat {info['fileFormat']!r}, only tfrecord is supported", file=sys.stderr)
        return 1
    out_dir = Path(args.out_root) / info["name"] / info["version"]
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    shutil.copyfile(src / "features.json", out_dir / "features.json")
    splits, summary = [], {}
    for split in info["splits"]:
        records = read_split(src, info, split)
        new = write_split(out_dir, info, split, records, args.copies, int(args.shard_mb * 1e6))
        splits.append(new)
        summary[split["name"]] = {"episodes": sum(int(n) for n in new["shardLengths"]),
                                  "shards": len(new["shardLengths"]), "bytes": int(new["numBytes"])}
    info["splits"] = splits
    (out_dir / "dataset_info.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    total = sum(p.stat().st_size for p in out_dir.iterdir())
    print(json.dumps({"out": str(out_dir), "splits": summary, "bytes": total}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
