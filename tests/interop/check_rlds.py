#!/usr/bin/env python3
"""Independent TensorFlow Datasets checks of the RLDS datasets scizor-convert reads and writes.

Why this exists: the Rust tests must not judge the Rust RLDS reader and writer with themselves alone.
This script reads datasets with tensorflow-datasets (what Octo, OpenVLA and dlimp use:
`tfds.builder_from_directory` + `as_dataset(..., decoders={"steps": SkipDecoding()})`) and checks the
contract of /work/shared/reference/format-rlds.md (sections 2, 4 and 8.1).

Subcommands (exit 0 and a one-line JSON summary on stdout when everything holds; exit 1 with one
problem per line on stderr otherwise):

  dump VERSION_DIR OUT.json
      Writes every episode of every split (splits sorted by name, episodes in TFDS order, which with
      shuffle_files=False is shard order then record order) as JSON:
        {"name", "version", "splits": {split: episodes},
         "episodes": [{"tfds_id", "split", "steps": {KEY: VALUE}, "episode_metadata": {KEY: VALUE}}]}
      KEY is the feature path below steps/ or episode_metadata/, nested dicts joined with "/".
      Numbers:      VALUE = {"dtype": numpy dtype name, "shape": [...], "values": [flat, row-major]}
                    (floats are written as the exact double of the stored value; the non-finite
                    ones, which JSON cannot hold, as the strings "nan", "inf", "-inf").
      Byte strings: VALUE = {"dtype": "bytes", "shape": [...], "sha256": [hex], "len": [bytes],
                    "text": [UTF-8 text, or null when 2000 bytes or longer or not UTF-8]}
      Images stay encoded: what is hashed are the stored bytes.

  loads VERSION_DIR [--expect-split NAME=EPISODES ...] [--expect-steps NAME=STEPS ...] [--decode]
      Loads the dataset with TFDS and iterates every split to the end (TFDS checks each shard's record
      count against shardLengths only while iterating, and TF checks every record's CRCs).  STEPS is
      the split's total number of steps.  --decode iterates with TFDS's default decoders instead
      (images decoded to pixels, steps a nested tf.data.Dataset), as a plain `tfds.load` user would.

  check-prune OUT_VERSION_DIR [--source SRC_VERSION_DIR]
      OUT is a pruned RLDS rewrite: every episode has is_first true exactly at step 0, is_last true
      exactly at its last step, is_terminal false before its last step; episode_metadata holds
      scizor_source_id (text), scizor_source_start and scizor_source_end (int64) with
      end - start == steps; steps/scizor_is_sample is one bool per step, at least one true.
      dataset_info.json: numBytes of each split equals the sum of the record payloads of its shards
      (walked through the TFRecord framing), the record counts equal shardLengths, and the shard files
      are exactly the ones the split's filename template names (zero-padded to at least 5 digits).
      With --source, every output episode must also equal the source episode named by
      scizor_source_id over steps [start, end): the same step keys, bit-exact values (is_first and
      is_last excepted) and the same episode metadata (the scizor_* keys excepted).

  compare DUMP_A.json DUMP_B.json [--ignore-ids]
      Two dumps are equal: name, version, split sizes, and the episodes in order with the same keys,
      dtypes, shapes and values.  Floats compare bit-exactly at their dtype's width (so -0.0 != 0.0,
      and a float32 written as its shortest decimal still matches).  --ignore-ids skips tfds_id.

Run as:  target/venv/bin/python tests/interop/check_rlds.py loads DIR --expect-split train=25
"""

from __future__ import annotations

import os

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # before TensorFlow is imported
os.environ.setdefault("TF_ENABLE_ONEDNN_OPTS", "0")  # else TF 2.21 logs a oneDNN notice regardless

import argparse
import hashlib
import json
import math
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import tensorflow as tf
import tensorflow_datasets as tfds
from absl import logging as absl_logging

tf.get_logger().setLevel("ERROR")
absl_logging.set_verbosity(absl_logging.ERROR)

TEXT_LIMIT = 2000  # byte strings at least this long get "text": null in a dump
RECORD_OVERHEAD = 16  # TFRecord framing: u64 length, u32 length CRC, payload, u32 payload CRC
DEFAULT_TEMPLATE = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"
MIN_SHARD_DIGITS = 5
SAMPLE_KEY = "scizor_is_sample"
SOURCE_KEYS = ("scizor_source_id", "scizor_source_start", "scizor_source_end")
REWRITTEN_FLAGS = ("is_first", "is_last")  # a pruner sets these per segment
MAX_PROBLEMS = 50  # problems printed before summarising


class CheckFailed(Exception):
    """A check found problems; each element of `problems` is one line of the failure report."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


def fail(message: str) -> NoReturn:
    """Stops with one problem."""
    raise CheckFailed([message])


# --------------------------------------------------------------------------------------------
# Reading with TFDS
# --------------------------------------------------------------------------------------------


def error_text(e: Exception) -> str:
    """An exception as "Type: message", without TF's op-wrapper noise around the message."""
    message = re.sub(r"\{\{function_node [^}]*\}\}\s*", "", str(e))
    message = re.sub(r"\s*\[Op:[A-Za-z]+\]( name: )?\s*$", "", message)
    return f"{type(e).__name__}: {message}"


def open_builder(version_dir: str) -> tfds.core.DatasetBuilder:
    """`tfds.builder_from_directory`, turning its exceptions into a failure naming the directory."""
    try:
        return tfds.builder_from_directory(version_dir)
    except Exception as e:  # noqa: BLE001 - any TFDS error means "does not load"
        fail(f"{version_dir}: tfds.builder_from_directory failed: {error_text(e)}")


def iter_episodes(builder: tfds.core.DatasetBuilder, split: str, decode: bool = False) -> Iterator[dict]:
    """Yields the episodes of one split as numpy dicts, in TFDS order, each with its "tfds_id".

    Without `decode`, steps stay undecoded (images are their stored bytes, steps a dict of arrays with
    a leading step dimension), as dlimp / Octo read them.  TFDS and TF errors (CRC, shardLengths,
    missing shards) are raised while iterating and become a failure naming the split and position.
    """
    kwargs: dict[str, Any] = {
        "shuffle_files": False,
        "read_config": tfds.ReadConfig(add_tfds_id=True),
    }
    if not decode:
        kwargs["decoders"] = {"steps": tfds.decode.SkipDecoding()}
    index = 0
    try:
        dataset = builder.as_dataset(split=split, **kwargs)
        for episode in dataset:
            if decode:
                yield episode  # tensors; steps is a tf.data.Dataset
            else:
                yield tfds.as_numpy(episode)
            index += 1
    except Exception as e:  # noqa: BLE001
        fail(f"split {split}: TFDS failed at episode {index}: {error_text(e)}")


def flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    """{"observation": {"image_0": x}} -> {"observation/image_0": x}."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, path + "/"))
        else:
            flat[path] = value
    return flat


def split_episode(episode: dict, where: str) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """(tfds_id, flat steps, flat episode_metadata) of an undecoded episode."""
    unknown = sorted(set(episode) - {"steps", "episode_metadata", "tfds_id"})
    if unknown:
        fail(f"{where}: top-level features other than steps and episode_metadata: {unknown}")
    if not isinstance(episode.get("steps"), dict):
        fail(f"{where}: no steps feature dict")
    steps = flatten(episode["steps"])
    metadata = flatten(episode.get("episode_metadata", {}))
    for key, value in {**steps, **metadata}.items():
        if not isinstance(value, (np.ndarray, np.generic, bytes)):
            fail(f"{where}: {key} is a {type(value).__name__} (ragged or nested data is not supported)")
    return episode["tfds_id"].decode(), steps, metadata


def num_steps(steps: dict[str, Any], where: str) -> int:
    """The episode length: the leading dimension, which every step feature must share."""
    lengths = {key: np.shape(value)[0] if np.ndim(value) else None for key, value in steps.items()}
    distinct = set(lengths.values())
    if not distinct:
        return 0
    if len(distinct) != 1 or None in distinct:
        fail(f"{where}: step features disagree on the number of steps: {lengths}")
    return int(distinct.pop())


# --------------------------------------------------------------------------------------------
# dump
# --------------------------------------------------------------------------------------------


def float_json(x: float) -> float | str:
    """A float exactly (as a double), or its name when JSON has no literal for it."""
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def value_json(value: Any) -> dict:
    """The dump form of one feature value (see the module docstring)."""
    array = np.asarray(value)
    shape = list(array.shape)
    if array.dtype == object or array.dtype.kind in "SU":
        items = [bytes(v) if not isinstance(v, str) else v.encode() for v in array.reshape(-1)]
        texts: list[str | None] = []
        for item in items:
            text = None
            if len(item) < TEXT_LIMIT:
                try:
                    text = item.decode("utf-8")
                except UnicodeDecodeError:
                    pass
            texts.append(text)
        return {
            "dtype": "bytes",
            "shape": shape,
            "sha256": [hashlib.sha256(item).hexdigest() for item in items],
            "len": [len(item) for item in items],
            "text": texts,
        }
    flat = array.reshape(-1)
    if array.dtype.kind == "f":
        values: list = [float_json(float(v)) for v in flat]
    elif array.dtype.kind == "b":
        values = [bool(v) for v in flat]
    elif array.dtype.kind in "iu":
        values = [int(v) for v in flat]
    else:
        fail(f"unsupported dtype {array.dtype}")
    return {"dtype": array.dtype.name, "shape": shape, "values": values}


def dump_dataset(version_dir: str) -> dict:
    """The whole dataset in dump form."""
    builder = open_builder(version_dir)
    splits: dict[str, int] = {}
    episodes: list[dict] = []
    for split in sorted(builder.info.splits.keys()):
        count = 0
        for episode in iter_episodes(builder, split):
            tfds_id, steps, metadata = split_episode(episode, f"split {split} episode {count}")
            episodes.append({
                "tfds_id": tfds_id,
                "split": split,
                "steps": {key: value_json(v) for key, v in sorted(steps.items())},
                "episode_metadata": {key: value_json(v) for key, v in sorted(metadata.items())},
            })
            count += 1
        splits[split] = count
    return {"name": builder.info.name, "version": str(builder.info.version), "splits": splits,
            "episodes": episodes}


def cmd_dump(args: argparse.Namespace) -> dict:
    """`dump VERSION_DIR OUT.json`: write the dump, return its summary."""
    dump = dump_dataset(args.version_dir)
    with open(args.out, "w") as f:
        json.dump(dump, f, sort_keys=True, separators=(",", ":"), allow_nan=False)
        f.write("\n")
    return {"out": args.out, "name": dump["name"], "version": dump["version"], "splits": dump["splits"]}


# --------------------------------------------------------------------------------------------
# loads
# --------------------------------------------------------------------------------------------


def parse_expectations(pairs: list[str], option: str) -> dict[str, int]:
    """["train=25", "val=3"] -> {"train": 25, "val": 3}."""
    parsed = {}
    for pair in pairs:
        name, sep, count = pair.partition("=")
        if not sep or not name or not count.isdigit():
            fail(f"{option} {pair!r}: expected NAME=COUNT")
        parsed[name] = int(count)
    return parsed


def count_split(builder: tfds.core.DatasetBuilder, split: str, decode: bool) -> tuple[int, int]:
    """(episodes, steps) of one split, iterated to the end."""
    episodes = steps = 0
    for episode in iter_episodes(builder, split, decode=decode):
        if decode:
            try:
                steps += sum(1 for _ in episode["steps"])
            except Exception as e:  # noqa: BLE001
                fail(f"split {split}: decoding the steps of episode {episodes} failed: {error_text(e)}")
        else:
            _, flat_steps, _ = split_episode(episode, f"split {split} episode {episodes}")
            steps += num_steps(flat_steps, f"split {split} episode {episodes}")
        episodes += 1
    return episodes, steps


def cmd_loads(args: argparse.Namespace) -> dict:
    """`loads VERSION_DIR [--expect-split ...] [--expect-steps ...] [--decode]`."""
    want_episodes = parse_expectations(args.expect_split, "--expect-split")
    want_steps = parse_expectations(args.expect_steps, "--expect-steps")
    builder = open_builder(args.version_dir)
    splits = {}
    for split in sorted(builder.info.splits.keys()):
        episodes, steps = count_split(builder, split, args.decode)
        splits[split] = {"episodes": episodes, "steps": steps}
    problems = []
    for name, want in sorted(want_episodes.items()):
        got = splits.get(name, {}).get("episodes")
        if got != want:
            problems.append(f"split {name}: {got if got is not None else 'no such split'} episodes, expected {want}")
    for name, want in sorted(want_steps.items()):
        got = splits.get(name, {}).get("steps")
        if got != want:
            problems.append(f"split {name}: {got if got is not None else 'no such split'} steps, expected {want}")
    if problems:
        raise CheckFailed(problems + [f"loaded: {json.dumps(splits, sort_keys=True)}"])
    return {"splits": splits}


# --------------------------------------------------------------------------------------------
# check-prune
# --------------------------------------------------------------------------------------------


def shard_names(template: str, dataset: str, split: str, file_format: str, num_shards: int) -> list[str]:
    """The shard file names TFDS derives from a filepathTemplate (tensorflow_datasets/core/naming.py)."""
    digits = max(len(str(num_shards)), MIN_SHARD_DIGITS)
    names = []
    for index in range(num_shards):
        x, y = f"{index:0{digits}d}", f"{num_shards:0{digits}d}"
        names.append(template.format(DATASET=dataset, SPLIT=split, FILEFORMAT=file_format,
                                     SHARD_INDEX=x, NUM_SHARDS=y, SHARD_X_OF_Y=f"{x}-of-{y}"))
    return names


def walk_records(path: Path) -> tuple[int, int]:
    """(records, payload bytes) of a TFRecord file, following the length fields to the exact end."""
    records = payload = 0
    size = path.stat().st_size
    with open(path, "rb") as f:
        offset = 0
        while offset < size:
            header = f.read(12)
            if len(header) < 12:
                fail(f"{path.name}: truncated record header at offset {offset}")
            length = int.from_bytes(header[:8], "little")
            offset += RECORD_OVERHEAD + length
            if offset > size:
                fail(f"{path.name}: record {records} at its offset runs past the end of the file")
            f.seek(offset)
            records += 1
            payload += length
    return records, payload


def check_files(version_dir: Path, info: dict) -> list[str]:
    """numBytes, shardLengths and shard names of dataset_info.json against the files on disk."""
    problems = []
    name = info.get("name", "")
    file_format = info.get("fileFormat", "tfrecord")
    if file_format != "tfrecord":
        return [f"dataset_info.json: fileFormat {file_format!r}, expected tfrecord"]
    expected_files: set[str] = set()
    prefixes = []
    for split in info.get("splits", []):
        split_name = split.get("name", "")
        lengths = [int(n) for n in split.get("shardLengths", [])]
        template = split.get("filepathTemplate", DEFAULT_TEMPLATE)
        names = shard_names(template, name, split_name, file_format, len(lengths))
        expected_files.update(names)
        prefixes.append(f"{name}-{split_name}.")
        payload_total = 0
        complete = True
        for shard, (file_name, length) in enumerate(zip(names, lengths)):
            path = version_dir / file_name
            if not path.is_file():
                problems.append(f"split {split_name}: shard {shard} file {file_name} is missing")
                complete = False
                continue
            records, payload = walk_records(path)
            payload_total += payload
            if records != length:
                problems.append(f"split {split_name}: {file_name} holds {records} records, shardLengths says {length}")
            if path.stat().st_size != payload + RECORD_OVERHEAD * records:
                problems.append(f"split {split_name}: {file_name} size is not payload + 16 per record")
        if "numBytes" not in split:
            problems.append(f"split {split_name}: dataset_info.json has no numBytes")
        elif complete and int(split["numBytes"]) != payload_total:
            problems.append(f"split {split_name}: numBytes {split['numBytes']}, record payloads sum to {payload_total}")
    for path in sorted(version_dir.iterdir()):
        if path.name.startswith(tuple(prefixes)) and path.name not in expected_files:
            problems.append(f"{path.name}: shard-like file not named by any split's template and shardLengths")
    return problems


def check_episode(tfds_id: str, steps: dict, metadata: dict, where: str) -> tuple[list[str], int, int]:
    """(problems, steps, samples) of one pruned episode."""
    problems: list[str] = []
    where = f"{where} ({tfds_id})"
    t = num_steps(steps, where)
    if t == 0:
        return [f"{where}: no steps"], 0, 0
    flags = {}
    for flag in ("is_first", "is_last", "is_terminal", SAMPLE_KEY):
        value = steps.get(flag)
        if value is None:
            problems.append(f"{where}: steps/{flag} is missing")
        elif value.dtype != np.bool_ or value.shape != (t,):
            problems.append(f"{where}: steps/{flag} is {value.dtype} {value.shape}, expected bool ({t},)")
        else:
            flags[flag] = value
    step = np.arange(t)
    if "is_first" in flags and not np.array_equal(flags["is_first"], step == 0):
        problems.append(f"{where}: is_first {flags['is_first'].astype(int).tolist()}, expected true at step 0 only")
    if "is_last" in flags and not np.array_equal(flags["is_last"], step == t - 1):
        problems.append(f"{where}: is_last {flags['is_last'].astype(int).tolist()}, expected true at step {t - 1} only")
    if "is_terminal" in flags and flags["is_terminal"][:-1].any():
        problems.append(f"{where}: is_terminal true before the last step, at steps "
                        f"{np.flatnonzero(flags['is_terminal'][:-1]).tolist()}")
    samples = int(flags[SAMPLE_KEY].sum()) if SAMPLE_KEY in flags else 0
    if SAMPLE_KEY in flags and samples == 0:
        problems.append(f"{where}: steps/{SAMPLE_KEY} has no true step")
    source_id, start, end = (metadata.get(key) for key in SOURCE_KEYS)
    if not isinstance(source_id, bytes):
        problems.append(f"{where}: episode_metadata/scizor_source_id is missing or not text ({type(source_id).__name__})")
    else:
        try:
            source_id.decode("utf-8")
        except UnicodeDecodeError:
            problems.append(f"{where}: episode_metadata/scizor_source_id is not UTF-8")
    range_ok = True
    for key, value in (("scizor_source_start", start), ("scizor_source_end", end)):
        if not isinstance(value, np.generic) or value.dtype != np.int64:
            range_ok = False
            problems.append(f"{where}: episode_metadata/{key} is missing or not an int64 scalar "
                            f"({getattr(value, 'dtype', type(value).__name__)})")
    if range_ok and (start < 0 or end - start != t):
        problems.append(f"{where}: source range [{start}, {end}) does not span its {t} steps")
    return problems, t, samples


def compare_to_source(steps: dict, metadata: dict, source: tuple[dict, dict], where: str) -> list[str]:
    """Problems of a pruned episode against the source episode it names, over [start, end)."""
    src_steps, src_metadata = source
    start, end = int(metadata["scizor_source_start"]), int(metadata["scizor_source_end"])
    problems = []
    src_t = num_steps(src_steps, where)
    if end > src_t:
        return [f"{where}: source range [{start}, {end}) runs past the source's {src_t} steps"]
    out_keys, src_keys = set(steps) - {SAMPLE_KEY}, set(src_steps)
    if out_keys != src_keys:
        problems.append(f"{where}: step keys differ from the source: extra {sorted(out_keys - src_keys)}, "
                        f"missing {sorted(src_keys - out_keys)}")
    for key in sorted((out_keys & src_keys) - set(REWRITTEN_FLAGS)):
        if not same_array(steps[key], src_steps[key][start:end]):
            problems.append(f"{where}: steps/{key} differs from source steps [{start}, {end})")
    out_meta, src_meta = set(metadata) - set(SOURCE_KEYS), set(src_metadata)
    if out_meta != src_meta:
        problems.append(f"{where}: episode_metadata keys differ from the source: extra "
                        f"{sorted(out_meta - src_meta)}, missing {sorted(src_meta - out_meta)}")
    for key in sorted(out_meta & src_meta):
        if not same_array(metadata[key], src_metadata[key]):
            problems.append(f"{where}: episode_metadata/{key} differs from the source")
    return problems


def same_array(a: Any, b: Any) -> bool:
    """Same dtype, shape and bytes (bit-exact floats; strings element by element)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype == object:
        return all(bytes(x) == bytes(y) for x, y in zip(a.reshape(-1), b.reshape(-1)))
    return a.tobytes() == b.tobytes()


def load_source(version_dir: str) -> dict[str, tuple[dict, dict]]:
    """Every episode of a source dataset by tfds_id: (flat steps, flat metadata)."""
    builder = open_builder(version_dir)
    episodes = {}
    for split in sorted(builder.info.splits.keys()):
        for index, episode in enumerate(iter_episodes(builder, split)):
            tfds_id, steps, metadata = split_episode(episode, f"source split {split} episode {index}")
            episodes[tfds_id] = (steps, metadata)
    return episodes


def check_pruned_episodes(version_dir: Path, source: dict | None) -> tuple[list[str], dict]:
    """(problems, per-split totals) of every episode of a pruned output, read with TFDS."""
    problems: list[str] = []
    builder = open_builder(str(version_dir))
    splits = {}
    for split in sorted(builder.info.splits.keys()):
        totals = {"episodes": 0, "steps": 0, "samples": 0}
        for index, episode in enumerate(iter_episodes(builder, split)):
            where = f"split {split} episode {index}"
            tfds_id, steps, metadata = split_episode(episode, where)
            found, t, samples = check_episode(tfds_id, steps, metadata, where)
            if source is not None and not found:
                source_id = metadata["scizor_source_id"].decode()
                if source_id not in source:
                    found.append(f"{where} ({tfds_id}): scizor_source_id {source_id!r} is not a tfds_id of the source")
                else:
                    found += compare_to_source(steps, metadata, source[source_id], f"{where} ({tfds_id})")
            problems += found
            totals["episodes"] += 1
            totals["steps"] += t
            totals["samples"] += samples
        splits[split] = totals
    return problems, splits


def cmd_check_prune(args: argparse.Namespace) -> dict:
    """`check-prune OUT_VERSION_DIR [--source SRC_VERSION_DIR]`: files first, then every episode."""
    version_dir = Path(args.version_dir)
    try:
        info = json.loads((version_dir / "dataset_info.json").read_text())
    except (OSError, ValueError) as e:
        fail(f"{version_dir}/dataset_info.json: {e}")
    problems = check_files(version_dir, info)
    source = load_source(args.source) if args.source else None
    try:
        found, splits = check_pruned_episodes(version_dir, source)
        problems += found
    except CheckFailed as e:  # TFDS could not read it: report that after the file problems
        problems += e.problems
    if problems:
        raise CheckFailed(problems)
    return {"splits": splits}


# --------------------------------------------------------------------------------------------
# compare
# --------------------------------------------------------------------------------------------


FLOAT_TYPES = {"float16": np.float16, "float32": np.float32, "float64": np.float64}


def same_number(x: Any, y: Any, dtype: str) -> bool:
    """Two dumped numbers are the same value: floats bit-exactly once rounded to their dtype (what
    dump writes is exact, a shortest decimal of the narrow type rounds back to the same bits; float()
    reads the "nan" / "inf" names), everything else by type and value (True is not 1)."""
    if dtype in FLOAT_TYPES:
        width = FLOAT_TYPES[dtype]
        try:
            return np.array(float(x), dtype=width).tobytes() == np.array(float(y), dtype=width).tobytes()
        except (TypeError, ValueError):
            return False
    return type(x) is type(y) and x == y


def compare_values(a: dict, b: dict) -> str | None:
    """Why two dump VALUEs differ, or None."""
    if a.get("dtype") != b.get("dtype"):
        return f"dtype {a.get('dtype')} vs {b.get('dtype')}"
    if a.get("shape") != b.get("shape"):
        return f"shape {a.get('shape')} vs {b.get('shape')}"
    if a["dtype"] == "bytes":
        for field in ("len", "sha256", "text"):
            if a.get(field) != b.get(field):
                index = next((i for i, (x, y) in enumerate(zip(a.get(field, []), b.get(field, []))) if x != y), None)
                return f"{field} differs" + (f" at element {index}" if index is not None else "")
        return None
    va, vb = a.get("values", []), b.get("values", [])
    if len(va) != len(vb):
        return f"{len(va)} vs {len(vb)} values"
    for index, (x, y) in enumerate(zip(va, vb)):
        if not same_number(x, y, a["dtype"]):
            return f"value {index}: {x!r} vs {y!r}"
    return None


def compare_features(a: dict, b: dict, where: str) -> list[str]:
    """Problems between two flat {KEY: VALUE} maps."""
    problems = []
    if set(a) != set(b):
        problems.append(f"{where}: keys only in A {sorted(set(a) - set(b))}, only in B {sorted(set(b) - set(a))}")
    for key in sorted(set(a) & set(b)):
        why = compare_values(a[key], b[key])
        if why:
            problems.append(f"{where}/{key}: {why}")
    return problems


def cmd_compare(args: argparse.Namespace) -> dict:
    """`compare DUMP_A.json DUMP_B.json [--ignore-ids]`."""
    dumps = []
    for path in (args.a, args.b):
        try:
            with open(path) as f:
                dumps.append(json.load(f))
        except (OSError, ValueError) as e:
            fail(f"{path}: {e}")
    a, b = dumps
    problems = []
    for field in ("name", "version", "splits"):
        if a.get(field) != b.get(field):
            problems.append(f"{field}: {a.get(field)!r} vs {b.get(field)!r}")
    ea, eb = a.get("episodes", []), b.get("episodes", [])
    if len(ea) != len(eb):
        problems.append(f"{len(ea)} vs {len(eb)} episodes")
    for index, (x, y) in enumerate(zip(ea, eb)):
        where = f"episode {index} ({x.get('split')} {x.get('tfds_id')})"
        if x.get("split") != y.get("split"):
            problems.append(f"{where}: split {x.get('split')!r} vs {y.get('split')!r}")
        if not args.ignore_ids and x.get("tfds_id") != y.get("tfds_id"):
            problems.append(f"{where}: tfds_id {x.get('tfds_id')!r} vs {y.get('tfds_id')!r}")
        for part in ("steps", "episode_metadata"):
            problems += compare_features(x.get(part, {}), y.get(part, {}), f"{where} {part}")
    if problems:
        raise CheckFailed(problems)
    return {"equal": True, "episodes": len(ea), "splits": a.get("splits"), "ignore_ids": args.ignore_ids}


# --------------------------------------------------------------------------------------------


def main() -> int:
    """Parses the subcommand, runs it, prints its JSON summary or its problems."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("dump", help="write every episode as JSON")
    p.add_argument("version_dir")
    p.add_argument("out")
    p.set_defaults(run=cmd_dump)
    p = sub.add_parser("loads", help="load and iterate every split with TFDS")
    p.add_argument("version_dir")
    p.add_argument("--expect-split", action="append", default=[], metavar="NAME=EPISODES")
    p.add_argument("--expect-steps", action="append", default=[], metavar="NAME=STEPS")
    p.add_argument("--decode", action="store_true", help="decode images (TFDS default decoders)")
    p.set_defaults(run=cmd_loads)
    p = sub.add_parser("check-prune", help="check a pruned RLDS output")
    p.add_argument("version_dir")
    p.add_argument("--source", help="source version directory to compare the kept steps with")
    p.set_defaults(run=cmd_check_prune)
    p = sub.add_parser("compare", help="compare two dumps")
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--ignore-ids", action="store_true")
    p.set_defaults(run=cmd_compare)
    args = parser.parse_args()
    try:
        summary = args.run(args)
    except CheckFailed as e:
        shown = e.problems[:MAX_PROBLEMS]
        if len(e.problems) > MAX_PROBLEMS:
            shown.append(f"... and {len(e.problems) - MAX_PROBLEMS} more problems")
        print(f"check_rlds.py {args.command}: FAILED", file=sys.stderr)
        print("\n".join(shown), file=sys.stderr)
        return 1
    print(json.dumps(summary, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
