#!/usr/bin/env python3
"""Independent pyarrow + PyAV checks of the LeRobot datasets scizor-convert reads and writes.

Why this exists: the Rust tests must not judge the Rust LeRobot reader and writer with themselves
alone. This script reads a dataset with pyarrow (the Parquet files) and PyAV (the MP4 files) only,
no lerobot and no torch, and checks the invariants of /work/shared/reference/format-lerobot.md §11
for v3.0 and v2.x (v2.0 / v2.1, chosen by info.json `codebase_version`). scripts/check-lerobot.sh is
the heavy counterpart that loads a v3.0 dataset with lerobot itself.

Subcommands:

  check ROOT [--expect-episodes N] [--expect-frames N] [--decode-all]
      Prints one JSON object on stdout,
        {"root", "codebase_version", "episodes", "frames", "videos_checked", "frames_decoded",
         "violations": [...], "violations_total", "notes": [...] (only when there are notes)}
      (episodes: rows of the episode metadata; frames: data rows read; videos_checked: distinct MP4
      files probed; frames_decoded: frames found by lerobot's timestamp rule, --decode-all only)
      and exits 1 when there is any violation (also listed on stderr, one per line). Notes are not
      violations: a video whose keyframes are more than 2 frames apart (lerobot's g=2) is valid
      but slow to read at random. Checked:
        info.json   parses; fps, chunks_size and the size fields > 0; the five default features;
                    total_episodes / total_frames / total_tasks equal the episode / data / task rows;
                    splits are "a:b" over episodes tiling 0:total_episodes from train; v2: total_videos
                    and total_chunks.
        data        every non-video feature is a column, no video feature is; Arrow types fit the
                    feature dtype and shape the way lerobot casts them (shape [1]: a scalar column,
                    never a list; [n]: a list or fixed_size_list of n); global `index` equals the
                    row position over the data files in lerobot's load order (v3: sorted
                    data/*/*.parquet; v2: episode order);
                    per episode: rows contiguous in the file its metadata names, `index` inside
                    [dataset_from_index, dataset_to_index) (v2: cumulative lengths) and running
                    from..to-1, to - from = length, frame_index 0..length-1, |timestamp -
                    frame_index/fps| <= 1e-4, episode ranges contiguous and increasing.
        episodes    episode_index = 0..N-1 positionally; task_index < total_tasks and the episode's
                    `tasks` equals the set of task strings its frames use.
        videos      per video key and episode: the file exists; PyAV probe (packets, no decoding):
                    codec, pix_fmt, width, height and fps equal the feature's info block (and the
                    shape), v2: packets = length; v3: 0 <= from < to, episodes sharing a file ordered
                    and not overlapping, to - from = length/fps within one frame, to <= stream end +
                    one frame, the packets with pts in [from, to) number length.
        decode-all  (with --decode-all) every frame of every video file is decoded; each frame of
                    each episode is looked up the way lerobot does (v3: from_timestamp + timestamp in
                    the concatenated file; v2: timestamp in the episode's file; nearest frame pts,
                    |delta| < 1e-4) and the frames found per episode must number `length`, distinct.
        stats       meta/stats.json (v3, v2.0; v2.1 when present) and, v2.1, every line of
                    meta/episodes_stats.jsonl, v3 the stats/<feature>/<stat> episode columns: min,
                    max, mean, std, count for every non-string feature; image and video stats
                    shaped (C,1,1).

  dump ROOT --episode E --column C
      Prints {"episode", "column", "arrow_type", "rows", "values"} with the values of data column C
      in the rows of episode E, in row order, as pyarrow's to_pylist gives them: floats as the exact
      double of the stored value (NaN and infinities as the strings "nan", "inf", "-inf"), lists as
      lists, binary values (image bytes) as {"sha256", "len"}.

  mp4-sha ROOT
      Prints {relative path: sha256} for every .mp4 file under ROOT (to prove that a pruned output
      reuses its source's video files byte for byte).

Run as:  target/venv/bin/python tests/interop/check_lerobot.py check DIR --expect-episodes 20 --decode-all
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import av
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

TOLERANCE_S = 1e-4  # lerobot's default tolerance_s for timestamps and video frame lookups
DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
STAT_KEYS = ("min", "max", "mean", "std", "count")
VISUAL = ("image", "video")
MAX_VIOLATIONS = 200  # listed in the JSON summary; violations_total counts all
MAX_IDS = 20  # episode ids spelled out in one aggregated violation


def ranges(ids: list[int]) -> str:
    """[0, 1, 2, 5, 7, 8] -> "0-2, 5, 7-8", cut after MAX_IDS runs."""
    runs: list[list[int]] = []
    for i in sorted(ids):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    text = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:MAX_IDS])
    return text + (f", ... ({len(runs) - MAX_IDS} more runs)" if len(runs) > MAX_IDS else "")


def fill(template: str, **values: Any) -> str:
    """A path template of info.json (a Python format string, e.g. "{chunk_index:03d}")."""
    return template.format(**values)


# --------------------------------------------------------------------------------------------
# Reading the dataset
# --------------------------------------------------------------------------------------------


class Fatal(Exception):
    """The dataset cannot be read far enough to check more."""


@dataclass
class Episode:
    """One row of the episode metadata, normalised over v2 and v3."""

    position: int
    episode_index: int
    length: int
    tasks: list[str]
    row: dict[str, Any]  # the raw metadata row (v3 columns by name)
    data_file: str | None = None  # relative path the metadata names
    from_index: int | None = None
    to_index: int | None = None


@dataclass
class DataFile:
    """One data Parquet file: its default columns and its schema."""

    rel: str
    schema: pa.Schema
    columns: dict[str, np.ndarray]
    rows: int


@dataclass
class VideoProbe:
    """What PyAV says about one MP4 file, packets only (no decoding)."""

    codec: str | None = None
    pix_fmt: str | None = None
    width: int = 0
    height: int = 0
    fps: float = 0.0
    pts: np.ndarray = field(default_factory=lambda: np.zeros(0))  # packet pts in seconds, sorted
    end: float = 0.0  # max(pts + duration) in seconds
    max_keyframe_gap: int = 0  # most packets from one keyframe to the next (or to the end)
    error: str | None = None


class Dataset:
    """The metadata and data of a LeRobot root, read with pyarrow; problems go to `violations`."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.violations: list[str] = []
        try:
            self.info = json.loads((root / "meta" / "info.json").read_text())
        except (OSError, ValueError) as e:
            raise Fatal(f"meta/info.json: {e}") from e
        if not isinstance(self.info, dict):
            raise Fatal("meta/info.json is not an object")
        self.version = str(self.info.get("codebase_version"))
        if self.version not in ("v2.0", "v2.1", "v3.0"):
            raise Fatal(f"meta/info.json codebase_version {self.version!r}: expected v2.0, v2.1 or v3.0")
        self.v3 = self.version == "v3.0"
        self.features: dict[str, dict] = self.info.get("features") or {}
        if not isinstance(self.features, dict) or not self.features:
            raise Fatal("meta/info.json has no features")
        fps = self.info.get("fps")
        if not isinstance(fps, (int, float)) or isinstance(fps, bool) or fps <= 0:
            raise Fatal(f"meta/info.json fps {fps!r}: must be a number > 0")
        self.fps = float(fps)
        self.chunks_size = self.info.get("chunks_size")
        self.video_keys = [k for k, f in self.features.items() if f.get("dtype") == "video"]
        self.tasks = self.load_tasks()
        self.episodes = self.load_episodes()

    def bad(self, message: str) -> None:
        self.violations.append(message)

    # --- tasks and episodes ----------------------------------------------------------------

    def load_tasks(self) -> dict[int, str]:
        """task_index -> task string."""
        tasks: dict[int, str] = {}
        if self.v3:
            path = self.root / "meta" / "tasks.parquet"
            try:
                table = pq.read_table(path)
            except (OSError, pa.ArrowException) as e:
                self.bad(f"meta/tasks.parquet: {e}")
                return tasks
            name = None
            for candidate in ["task", "__index_level_0__", *self.pandas_index(table.schema)]:
                if candidate in table.column_names:
                    name = candidate
                    break
            if name is None or "task_index" not in table.column_names:
                self.bad(f"meta/tasks.parquet: needs task_index and a task column (task or "
                         f"__index_level_0__), has {table.column_names}")
                return tasks
            pairs = zip(table.column("task_index").to_pylist(), table.column(name).to_pylist())
        else:
            pairs = []
            for n, line in enumerate(self.jsonl("tasks.jsonl")):
                if "task_index" not in line or "task" not in line:
                    self.bad(f"meta/tasks.jsonl line {n + 1}: needs task_index and task")
                    continue
                pairs.append((line["task_index"], line["task"]))
        for index, task in pairs:
            if index in tasks:
                self.bad(f"tasks: task_index {index} appears twice")
            tasks[index] = task
        if sorted(tasks) != list(range(len(tasks))):
            self.bad(f"tasks: task_index values are not 0..{len(tasks) - 1}: {sorted(tasks)[:10]}")
        return tasks

    @staticmethod
    def pandas_index(schema: pa.Schema) -> list[str]:
        meta = (schema.metadata or {}).get(b"pandas")
        if not meta:
            return []
        try:
            return [c for c in json.loads(meta).get("index_columns", []) if isinstance(c, str)]
        except ValueError:
            return []

    def jsonl(self, name: str) -> list[dict]:
        path = self.root / "meta" / name
        try:
            lines = path.read_text().splitlines()
        except OSError as e:
            self.bad(f"meta/{name}: {e}")
            return []
        out = []
        for n, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                out.append(json.loads(line))
            except ValueError as e:
                self.bad(f"meta/{name} line {n + 1}: {e}")
        return out

    def load_episodes(self) -> list[Episode]:
        episodes = []
        if self.v3:
            files = sorted((self.root / "meta" / "episodes").glob("*/*.parquet"))
            if not files:
                raise Fatal("meta/episodes/*/*.parquet: no episode metadata files")
            for path in files:
                try:
                    table = pq.read_table(path)
                except (OSError, pa.ArrowException) as e:
                    raise Fatal(f"{path.relative_to(self.root)}: {e}") from e
                for name in ("episode_index", "length", "tasks", "data/chunk_index", "data/file_index",
                             "dataset_from_index", "dataset_to_index"):
                    if name not in table.column_names:
                        raise Fatal(f"{path.relative_to(self.root)}: no column {name}")
                rel = path.relative_to(self.root).as_posix()
                for row in table.to_pylist():
                    ep = Episode(len(episodes), row["episode_index"], row["length"], list(row["tasks"] or []), row)
                    try:
                        ep.data_file = fill(self.info.get("data_path", ""), chunk_index=row["data/chunk_index"],
                                            file_index=row["data/file_index"])
                    except (KeyError, ValueError, IndexError) as e:
                        raise Fatal(f"info.json data_path {self.info.get('data_path')!r}: {e}") from e
                    ep.from_index, ep.to_index = row["dataset_from_index"], row["dataset_to_index"]
                    own = (row.get("meta/episodes/chunk_index"), row.get("meta/episodes/file_index"))
                    if None not in own and not rel.endswith(f"chunk-{own[0]:03d}/file-{own[1]:03d}.parquet"):
                        self.bad(f"episode {ep.episode_index}: meta/episodes/chunk_index,file_index {own} "
                                 f"do not name the file holding it ({rel})")
                    episodes.append(ep)
        else:
            start = 0
            for line in self.jsonl("episodes.jsonl"):
                if not {"episode_index", "length"} <= set(line):
                    self.bad(f"meta/episodes.jsonl: line without episode_index and length: {str(line)[:100]}")
                    continue
                ep = Episode(len(episodes), line["episode_index"], line["length"], list(line.get("tasks") or []), line)
                ep.from_index, ep.to_index = start, start + ep.length
                start += ep.length
                chunk = ep.episode_index // self.chunks_size if isinstance(self.chunks_size, int) and self.chunks_size > 0 else 0
                try:
                    ep.data_file = fill(self.info.get("data_path", ""), episode_chunk=chunk,
                                        episode_index=ep.episode_index)
                except (KeyError, ValueError, IndexError) as e:
                    raise Fatal(f"info.json data_path {self.info.get('data_path')!r}: {e}") from e
                episodes.append(ep)
        return episodes

    # --- data ------------------------------------------------------------------------------

    def read_data_file(self, rel: str) -> DataFile:
        path = self.root / rel
        pf = pq.ParquetFile(path)
        schema = pf.schema_arrow
        present = [c for c in DEFAULT_FEATURES if c in schema.names]
        table = pf.read(columns=present)
        columns = {c: table.column(c).to_numpy() for c in present}
        return DataFile(rel, schema, columns, table.num_rows)

    def load_data(self) -> list[DataFile]:
        """The data files in lerobot's load order (v3: sorted glob; v2: episode order, files that
        exist); missing v2 files are reported, aggregated."""
        files: list[DataFile] = []
        if self.v3:
            names = sorted(p.relative_to(self.root).as_posix() for p in (self.root / "data").glob("*/*.parquet"))
            if not names:
                self.bad("data/*/*.parquet: no data files")
        else:
            names, missing = [], []
            for ep in self.episodes:
                if (self.root / ep.data_file).is_file():
                    names.append(ep.data_file)
                else:
                    missing.append(ep.episode_index)
            if missing:
                self.bad(f"data files missing for {len(missing)} of {len(self.episodes)} episodes "
                         f"({self.info.get('data_path')}): episodes {ranges(missing)}")
        for rel in names:
            try:
                files.append(self.read_data_file(rel))
            except (OSError, pa.ArrowException) as e:
                self.bad(f"{rel}: unreadable: {e}")
        return files


# --------------------------------------------------------------------------------------------
# check
# --------------------------------------------------------------------------------------------


def arrow_value_type(dtype: str) -> pa.DataType | None:
    if dtype == "string":
        return pa.string()
    try:
        return pa.from_numpy_dtype(np.dtype(dtype))
    except TypeError:
        return None


def check_column_type(name: str, feature: dict, typ: pa.DataType, column: pa.ChunkedArray | None) -> str | None:
    """Why an Arrow column does not hold `feature` (dtype, shape), or None."""
    dtype, shape = feature.get("dtype"), list(feature.get("shape") or [])
    if dtype == "image":
        if not pa.types.is_struct(typ) or {typ.field(i).name for i in range(typ.num_fields)} != {"bytes", "path"}:
            return f"image feature {name} is {typ}, expected struct<bytes, path>"
        return None
    want = arrow_value_type(dtype)
    if want is None:
        return None  # a dtype this checker does not know (e.g. language): not judged
    leaf, depth, sizes = typ, 0, []
    while pa.types.is_list(leaf) or pa.types.is_large_list(leaf) or pa.types.is_fixed_size_list(leaf):
        sizes.append(leaf.list_size if pa.types.is_fixed_size_list(leaf) else None)
        leaf, depth = leaf.value_type, depth + 1
    if dtype == "string" and leaf in (pa.string(), pa.large_string()):
        return None
    if leaf != want:
        return f"{name}: Arrow type {typ}, feature dtype {dtype}"
    if shape == [1]:  # lerobot's Value(dtype): datasets cannot cast a list column to it
        return None if depth == 0 else f"{name}: Arrow type {typ} for shape [1], expected a scalar {want}"
    if depth != len(shape):
        return f"{name}: Arrow type {typ} has {depth} list levels, feature shape {shape}"
    if depth == 1 and sizes[0] is not None and sizes[0] != shape[0]:
        return f"{name}: fixed_size_list of {sizes[0]}, feature shape {shape}"
    if depth == 1 and sizes[0] is None and column is not None and len(column):
        lengths = pc.list_value_length(column)
        lo, hi = pc.min(lengths).as_py(), pc.max(lengths).as_py()
        if lo != shape[0] or hi != shape[0]:
            return f"{name}: list lengths {lo}..{hi}, feature shape {shape}"
    return None


def channels_of(feature: dict) -> int:
    """The channel count of an image/video feature: the axis named channel(s)/rgb, else the last."""
    shape, names = list(feature.get("shape") or []), feature.get("names")
    if isinstance(names, list) and len(names) == len(shape):
        for axis, name in enumerate(names):
            if isinstance(name, str) and name.lower() in ("channel", "channels", "rgb", "c"):
                return int(shape[axis])
    return int(shape[-1]) if shape else 3


def hw_of(feature: dict) -> tuple[int | None, int | None]:
    shape, names = list(feature.get("shape") or []), feature.get("names")
    if isinstance(names, list) and len(names) == len(shape) and "height" in names and "width" in names:
        return int(shape[names.index("height")]), int(shape[names.index("width")])
    if len(shape) == 3:  # HWC unless the first axis looks like channels
        return (shape[1], shape[2]) if shape[0] in (1, 3, 4) and shape[2] not in (1, 3, 4) else (shape[0], shape[1])
    return None, None


class Checker:
    def __init__(self, ds: Dataset, decode_all: bool) -> None:
        self.ds = ds
        self.decode_all = decode_all
        self.bad = ds.bad
        self.probes: dict[str, VideoProbe] = {}
        self.decoded: dict[str, np.ndarray | str] = {}
        self.frames_decoded = 0
        self.data_rows = 0

    # --- info ------------------------------------------------------------------------------

    def check_info(self) -> None:
        ds, info = self.ds, self.ds.info
        if not isinstance(ds.chunks_size, int) or ds.chunks_size <= 0:
            self.bad(f"info.json chunks_size {ds.chunks_size!r}: must be an integer > 0")
        if ds.v3:
            for key in ("data_files_size_in_mb", "video_files_size_in_mb"):
                value = info.get(key)
                if not isinstance(value, (int, float)) or value <= 0:
                    self.bad(f"info.json {key} {value!r}: must be > 0")
        if not isinstance(info.get("fps"), int):
            self.bad(f"info.json fps {info.get('fps')!r}: lerobot writes an integer")
        for name in DEFAULT_FEATURES:
            if name not in ds.features:
                self.bad(f"info.json features: default feature {name} missing")
        if ds.video_keys and not info.get("video_path"):
            self.bad("info.json video_path is empty but there are video features")
        for key in ("total_episodes", "total_frames", "total_tasks"):
            if not isinstance(info.get(key), int):
                self.bad(f"info.json {key} {info.get(key)!r}: must be an integer")

    def check_totals(self) -> None:
        ds, info = self.ds, self.ds.info
        n = len(ds.episodes)
        lengths = sum(ep.length for ep in ds.episodes)
        if info.get("total_episodes") != n:
            self.bad(f"info.json total_episodes {info.get('total_episodes')} != {n} episode metadata rows")
        if info.get("total_frames") != self.data_rows:
            self.bad(f"info.json total_frames {info.get('total_frames')} != {self.data_rows} data rows")
        if lengths != self.data_rows:
            self.bad(f"sum of episode lengths {lengths} != {self.data_rows} data rows")
        if info.get("total_tasks") != len(ds.tasks):
            self.bad(f"info.json total_tasks {info.get('total_tasks')} != {len(ds.tasks)} task rows")
        splits = info.get("splits")
        if not isinstance(splits, dict) or "train" not in splits:
            self.bad(f"info.json splits {splits!r}: needs a train split")
        else:
            total = info.get("total_episodes")
            ranges = []
            for name, value in splits.items():
                a, sep, b = str(value).partition(":")
                if not sep or not a.isdigit() or not b.isdigit() or int(a) > int(b) or int(b) > n:
                    self.bad(f"info.json splits.{name} {value!r}: expected \"start:end\" within 0..{n}")
                else:
                    ranges.append((int(a), int(b), name))
            # train alone covers every episode; train with others (a `split` output: train, val)
            # they tile 0..total_episodes from 0, train first.
            ranges.sort()
            tiled = ranges and ranges[0][0] == 0 and ranges[-1][1] == n and all(
                x[1] == y[0] for x, y in zip(ranges, ranges[1:]))
            if total != n or not tiled or ranges[0][2] != "train":
                self.bad(f"info.json splits {splits!r} do not tile 0:{n} from a train split ({n} episodes)")
        if not ds.v3:
            if info.get("total_videos") != len(ds.video_keys) * n:
                self.bad(f"info.json total_videos {info.get('total_videos')} != {len(ds.video_keys)} video keys "
                         f"x {n} episodes")
            if isinstance(ds.chunks_size, int) and ds.chunks_size > 0:
                chunks = max(1, math.ceil(n / ds.chunks_size)) if n else 0
                if info.get("total_chunks") != chunks:
                    self.bad(f"info.json total_chunks {info.get('total_chunks')} != {chunks}")

    # --- data ------------------------------------------------------------------------------

    def check_schema(self, df: DataFile) -> None:
        names = set(df.schema.names)
        for key in self.ds.video_keys:
            if key in names:
                self.bad(f"{df.rel}: video feature {key} is a data column")
        missing = [k for k, f in self.ds.features.items() if f.get("dtype") != "video" and k not in names]
        if missing:
            self.bad(f"{df.rel}: feature columns missing: {missing}")
        table = None
        for key, feature in self.ds.features.items():
            if feature.get("dtype") == "video" or key not in names:
                continue
            typ = df.schema.field(key).type
            column = None
            if (pa.types.is_list(typ) or pa.types.is_large_list(typ)) and len(feature.get("shape") or []) == 1:
                if table is None:
                    table = pq.read_table(self.ds.root / df.rel)
                column = table.column(key)
            why = check_column_type(key, feature, typ, column)
            if why:
                self.bad(f"{df.rel}: {why}")

    def check_data(self, files: list[DataFile]) -> None:
        ds = self.ds
        for df in files:
            self.check_schema(df)
            missing = [c for c in DEFAULT_FEATURES if c not in df.columns]
            if missing:
                self.bad(f"{df.rel}: default columns missing: {missing}")
        usable = [df for df in files if all(c in df.columns for c in DEFAULT_FEATURES)]
        self.data_rows = sum(df.rows for df in files)
        if not usable:
            return
        col = {c: np.concatenate([df.columns[c] for df in usable]) for c in DEFAULT_FEATURES}
        file_of = np.concatenate([np.full(df.rows, i) for i, df in enumerate(usable)])
        rel_of = [df.rel for df in usable]
        total = len(col["index"])
        positions = np.arange(total)
        wrong = np.flatnonzero(col["index"] != positions)
        if len(wrong):
            r = int(wrong[0])
            self.bad(f"global index is not the row position 0..{total - 1} over the data files in load order: "
                     f"{len(wrong)} rows differ, first row {r} ({rel_of[file_of[r]]}) has index {int(col['index'][r])}")

        by_episode: dict[int, np.ndarray] = {}
        order = np.argsort(col["episode_index"], kind="stable")
        values, starts = np.unique(col["episode_index"][order], return_index=True)
        for k, value in enumerate(values):
            end = starts[k + 1] if k + 1 < len(starts) else len(order)
            by_episode[int(value)] = order[starts[k]:end]
        known = {ep.episode_index for ep in ds.episodes}
        stray = sorted(set(by_episode) - known)
        if stray:
            self.bad(f"data rows with episode_index values not in the episode metadata: {ranges(stray)}")

        problems: dict[str, list[int]] = {}

        def note(kind: str, ep: int) -> None:
            problems.setdefault(kind, []).append(ep)

        prev_to = 0
        for ep in ds.episodes:
            e = ep.episode_index
            if ep.from_index is not None and ds.v3:
                if ep.to_index - ep.from_index != ep.length:
                    self.bad(f"episode {e}: dataset_to_index - dataset_from_index = "
                             f"{ep.to_index - ep.from_index}, length {ep.length}")
                if ep.from_index != prev_to:
                    self.bad(f"episode {e}: dataset_from_index {ep.from_index}, previous episode ends at {prev_to}")
                prev_to = ep.to_index
            rows = by_episode.get(e)
            if rows is None:
                if ds.v3 or (ds.root / ep.data_file).is_file():
                    self.bad(f"episode {e}: no data rows")
                continue
            where = f"episode {e}"
            if len(rows) != ep.length:
                self.bad(f"{where}: {len(rows)} data rows, length {ep.length}")
            if np.any(np.diff(rows) != 1):
                note("rows not contiguous", e)
            files_used = {rel_of[i] for i in np.unique(file_of[rows])}
            if files_used != {ep.data_file}:
                self.bad(f"{where}: rows in {sorted(files_used)}, metadata names {ep.data_file}")
            index = col["index"][rows]
            want = np.arange(ep.from_index, ep.from_index + len(rows))
            if not np.array_equal(index, want):
                self.bad(f"{where}: index runs {int(index[0])}..{int(index[-1])}, expected "
                         f"{ep.from_index}..{ep.to_index - 1} ([dataset_from_index, dataset_to_index))"
                         if ds.v3 else
                         f"{where}: index runs {int(index[0])}..{int(index[-1])}, expected {ep.from_index}.."
                         f"{ep.to_index - 1} (cumulative episode lengths)")
            frame_index = col["frame_index"][rows]
            if not np.array_equal(frame_index, np.arange(len(rows))):
                bad_at = int(np.flatnonzero(frame_index != np.arange(len(rows)))[0])
                self.bad(f"{where}: frame_index is not 0..{len(rows) - 1} (row {bad_at} has {int(frame_index[bad_at])})")
            ts = col["timestamp"][rows].astype(np.float64)
            dev = np.abs(ts - frame_index / ds.fps)
            if dev.size and dev.max() > TOLERANCE_S:
                at = int(dev.argmax())
                self.bad(f"{where}: timestamp {ts[at]:.6f} at frame {int(frame_index[at])}, frame_index/fps = "
                         f"{frame_index[at] / ds.fps:.6f} (|delta| {dev.max():.2e} > {TOLERANCE_S})")
            task_ids = np.unique(col["task_index"][rows])
            out_of_range = [int(t) for t in task_ids if t < 0 or t >= (ds.info.get("total_tasks") or 0) or int(t) not in ds.tasks]
            if out_of_range:
                self.bad(f"{where}: task_index {out_of_range} not in the tasks table / >= total_tasks")
            used = {ds.tasks[int(t)] for t in task_ids if int(t) in ds.tasks}
            if not out_of_range and used != set(ep.tasks):
                self.bad(f"{where}: tasks {sorted(ep.tasks)} but its frames use {sorted(used)}")
            if np.any(col["episode_index"][rows] != e):
                note("episode_index column differs", e)
        for kind, eps in problems.items():
            self.bad(f"{kind} in episodes {ranges(eps)}")

    def check_episode_order(self) -> None:
        out_of_place = [ep.episode_index for ep in self.ds.episodes if ep.episode_index != ep.position]
        if out_of_place:
            self.bad(f"episode_index is not positional 0..{len(self.ds.episodes) - 1}: "
                     f"{len(out_of_place)} rows differ, first position "
                     f"{next(ep.position for ep in self.ds.episodes if ep.episode_index != ep.position)} "
                     f"has episode_index {out_of_place[0]}")
        for ep in self.ds.episodes:
            if ep.length <= 0:
                self.bad(f"episode {ep.episode_index}: length {ep.length}")

    # --- videos ----------------------------------------------------------------------------

    def probe(self, rel: str) -> VideoProbe:
        if rel in self.probes:
            return self.probes[rel]
        p = VideoProbe()
        try:
            with av.open(str(self.ds.root / rel)) as container:
                if not container.streams.video:
                    raise ValueError("no video stream")
                stream = container.streams.video[0]
                cc = stream.codec_context
                p.codec = cc.codec.canonical_name
                p.pix_fmt = cc.pix_fmt
                p.width, p.height = cc.width, cc.height
                p.fps = float(stream.average_rate) if stream.average_rate else 0.0
                tb = float(stream.time_base)
                pts, end, keys = [], 0.0, []
                for packet in container.demux(stream):
                    if packet.pts is None or packet.size == 0:
                        continue
                    if packet.is_keyframe:
                        keys.append(len(pts))
                    pts.append(packet.pts * tb)
                    end = max(end, (packet.pts + (packet.duration or 0)) * tb)
                p.pts, p.end = np.sort(np.array(pts)), end
                p.max_keyframe_gap = int(np.diff(keys + [len(pts)]).max()) if keys else len(pts)
        except Exception as e:  # noqa: BLE001 - any PyAV error: the file does not probe
            p.error = f"{type(e).__name__}: {e}"
        self.probes[rel] = p
        return p

    def decode(self, rel: str) -> np.ndarray | str:
        """Sorted presentation times (s) of every decoded frame, or the decoding error."""
        if rel not in self.decoded:
            try:
                with av.open(str(self.ds.root / rel)) as container:
                    stream = container.streams.video[0]
                    stream.thread_type = "AUTO"
                    self.decoded[rel] = np.sort(np.array([f.time for f in container.decode(stream) if f.pts is not None], dtype=np.float64))
            except Exception as e:  # noqa: BLE001
                self.decoded[rel] = f"{type(e).__name__}: {e}"
        return self.decoded[rel]

    def check_stream_info(self, key: str, rel: str, p: VideoProbe) -> None:
        feature = self.ds.features[key]
        block = feature.get("info") or feature.get("video_info")
        if not isinstance(block, dict):
            self.bad(f"info.json features.{key}: no info block (video.codec, video.fps, ...)")
            block = {}
        expect = {
            "video.codec": (block.get("video.codec"), p.codec),
            "video.pix_fmt": (block.get("video.pix_fmt"), p.pix_fmt),
            "video.width": (block.get("video.width"), p.width),
            "video.height": (block.get("video.height"), p.height),
        }
        for name, (want, got) in expect.items():
            if want is None:
                if block:
                    self.bad(f"info.json features.{key}.info: no {name}")
            elif want != got:
                self.bad(f"{rel}: {name} is {got!r}, info.json says {want!r}")
        want_fps = block.get("video.fps")
        if want_fps is not None and abs(float(want_fps) - p.fps) > 1e-3:
            self.bad(f"{rel}: average frame rate {p.fps:.4f}, info.json video.fps {want_fps}")
        if abs(p.fps - self.ds.fps) > 1e-3:
            self.bad(f"{rel}: average frame rate {p.fps:.4f}, dataset fps {self.ds.fps:g}")
        h, w = hw_of(feature)
        if h is not None and (h, w) != (p.height, p.width):
            self.bad(f"{rel}: {p.width}x{p.height}, feature shape says {w}x{h}")

    def lookup(self, times: np.ndarray, queries: np.ndarray) -> tuple[int, int]:
        """lerobot's rule: nearest frame pts to each query, found when |delta| < tolerance.
        Returns (frames found, distinct frames found)."""
        if not len(times):
            return 0, 0
        idx = np.clip(np.searchsorted(times, queries), 1, len(times) - 1) if len(times) > 1 else np.zeros(len(queries), int)
        if len(times) > 1:
            left = times[idx - 1]
            idx = np.where(np.abs(queries - left) <= np.abs(times[idx] - queries), idx - 1, idx)
        ok = np.abs(times[idx] - queries) < TOLERANCE_S
        return int(ok.sum()), len(np.unique(idx[ok]))

    def check_videos(self, timestamps: dict[int, np.ndarray]) -> None:
        ds = self.ds
        for key in ds.video_keys:
            missing: list[int] = []
            per_file: dict[str, list[tuple[float, float, int]]] = {}
            checked_info: set[str] = set()
            for ep in ds.episodes:
                e = ep.episode_index
                try:
                    if ds.v3:
                        chunk, file_ = ep.row.get(f"videos/{key}/chunk_index"), ep.row.get(f"videos/{key}/file_index")
                        if chunk is None or file_ is None:
                            self.bad(f"episode {e}: no videos/{key}/chunk_index, file_index columns")
                            continue
                        rel = fill(ds.info["video_path"], video_key=key, chunk_index=chunk, file_index=file_)
                    else:
                        rel = fill(ds.info["video_path"], video_key=key, episode_index=e,
                                   episode_chunk=e // ds.chunks_size)
                except (KeyError, ValueError, TypeError, ZeroDivisionError) as exc:
                    self.bad(f"info.json video_path {ds.info.get('video_path')!r}: {exc}")
                    return
                if not (ds.root / rel).is_file():
                    missing.append(e)
                    continue
                p = self.probe(rel)
                if p.error:
                    self.bad(f"{rel}: PyAV cannot open it: {p.error}")
                    continue
                if rel not in checked_info:
                    self.check_stream_info(key, rel, p)
                    checked_info.add(rel)
                frame = 1.0 / ds.fps
                where = f"episode {e} {key}"
                if ds.v3:
                    start = ep.row.get(f"videos/{key}/from_timestamp")
                    stop = ep.row.get(f"videos/{key}/to_timestamp")
                    if start is None or stop is None:
                        self.bad(f"{where}: no from_timestamp / to_timestamp")
                        continue
                    if not 0 <= start < stop:
                        self.bad(f"{where}: from_timestamp {start} / to_timestamp {stop}: need 0 <= from < to")
                    if abs((stop - start) - ep.length / ds.fps) > frame + TOLERANCE_S:
                        self.bad(f"{where}: to - from = {stop - start:.6f} s, length/fps = {ep.length / ds.fps:.6f} s "
                                 f"(more than one frame apart)")
                    if stop > p.end + frame + TOLERANCE_S:
                        self.bad(f"{where}: to_timestamp {stop:.6f} past the end of {rel} ({p.end:.6f} s) + one frame")
                    inside = int(np.searchsorted(p.pts, stop - TOLERANCE_S) - np.searchsorted(p.pts, start - TOLERANCE_S))
                    if inside != ep.length:
                        self.bad(f"{where}: {inside} frames in [{start:.6f}, {stop:.6f}) of {rel}, length {ep.length}")
                    per_file.setdefault(rel, []).append((start, stop, e))
                    offset = float(start)
                else:
                    if len(p.pts) != ep.length:
                        self.bad(f"{where}: {rel} holds {len(p.pts)} frames, length {ep.length}")
                    if abs(p.end - ep.length / ds.fps) > frame + TOLERANCE_S:
                        self.bad(f"{where}: {rel} lasts {p.end:.6f} s, length/fps = {ep.length / ds.fps:.6f} s")
                    offset = 0.0
                if self.decode_all and e in timestamps:
                    times = self.decode(rel)
                    if isinstance(times, str):
                        self.bad(f"{rel}: decoding failed: {times}")
                        continue
                    queries = offset + timestamps[e]
                    found, distinct = self.lookup(times, queries)
                    self.frames_decoded += found
                    if found != ep.length or distinct != found:
                        self.bad(f"{where}: lerobot's lookup (nearest pts, |delta| < {TOLERANCE_S}) finds "
                                 f"{found} of {len(queries)} frames ({distinct} distinct), length {ep.length}")
            if missing:
                self.bad(f"video {key}: files missing for {len(missing)} of {len(ds.episodes)} episodes: "
                         f"episodes {ranges(missing)}")
            for rel, spans in per_file.items():
                spans_by_episode = sorted(spans, key=lambda s: s[2])
                for (a0, b0, e0), (a1, b1, e1) in zip(spans_by_episode, spans_by_episode[1:]):
                    if a1 < b0 - TOLERANCE_S:
                        self.bad(f"{rel}: episode {e1} starts at {a1:.6f} s, before episode {e0} ends "
                                 f"({b0:.6f} s): episodes in one file must be ordered and not overlap")

    # --- stats -----------------------------------------------------------------------------

    def check_stat_block(self, where: str, key: str, stats: Any) -> None:
        feature = self.ds.features[key]
        if not isinstance(stats, dict):
            self.bad(f"{where}: no stats for {key}")
            return
        absent = [s for s in STAT_KEYS if s not in stats]
        if absent:
            self.bad(f"{where}: {key} lacks {absent}")
            return
        if feature.get("dtype") in VISUAL:
            c = channels_of(feature)
            for s in ("min", "max", "mean", "std"):
                if np.shape(stats[s]) != (c, 1, 1):
                    self.bad(f"{where}: {key}.{s} has shape {list(np.shape(stats[s]))}, expected [{c}, 1, 1]")
        else:
            shape = tuple(feature.get("shape") or [1])
            for s in ("min", "max", "mean", "std"):
                if np.shape(stats[s]) != shape and np.size(stats[s]) != int(np.prod(shape)):
                    self.bad(f"{where}: {key}.{s} has shape {list(np.shape(stats[s]))}, feature shape {list(shape)}")

    def stat_features(self) -> list[str]:
        return [k for k, f in self.ds.features.items() if f.get("dtype") != "string"]

    def check_stats(self) -> None:
        ds = self.ds
        path = ds.root / "meta" / "stats.json"
        if path.is_file():
            try:
                stats = json.loads(path.read_text())
            except ValueError as e:
                self.bad(f"meta/stats.json: {e}")
                stats = {}
            for key in self.stat_features():
                self.check_stat_block("meta/stats.json", key, stats.get(key))
        elif ds.version != "v2.1":
            self.bad("meta/stats.json missing")
        if ds.version == "v2.1":
            lines = ds.jsonl("episodes_stats.jsonl")
            by_index = {line.get("episode_index"): line.get("stats") for line in lines}
            missing = [ep.episode_index for ep in ds.episodes if ep.episode_index not in by_index]
            if missing:
                self.bad(f"meta/episodes_stats.jsonl: no line for episodes {ranges(missing)}")
            before = len(ds.violations)
            for ep in ds.episodes:
                if ep.episode_index in by_index:
                    for key in self.stat_features():
                        self.check_stat_block(f"meta/episodes_stats.jsonl episode {ep.episode_index}", key,
                                              (by_index[ep.episode_index] or {}).get(key))
                if len(ds.violations) - before > 20:
                    self.bad("meta/episodes_stats.jsonl: more problems not listed")
                    break
        if ds.v3 and ds.episodes:
            row = ds.episodes[0].row
            absent = [f"stats/{k}/{s}" for k in self.stat_features() for s in STAT_KEYS if f"stats/{k}/{s}" not in row]
            if absent:
                self.bad(f"meta/episodes: per-episode stats columns missing: {absent[:10]}"
                         + (f" and {len(absent) - 10} more" if len(absent) > 10 else ""))

    # --- all -------------------------------------------------------------------------------

    def run(self) -> None:
        self.check_info()
        files = self.ds.load_data()
        self.check_data(files)
        self.check_totals()
        self.check_episode_order()
        timestamps: dict[int, np.ndarray] = {}
        if self.decode_all and self.ds.video_keys:
            for df in files:
                if "timestamp" in df.columns and "episode_index" in df.columns:
                    for e in np.unique(df.columns["episode_index"]):
                        rows = df.columns["episode_index"] == e
                        ts = df.columns["timestamp"][rows].astype(np.float64)
                        timestamps[int(e)] = np.concatenate([timestamps.get(int(e), np.zeros(0)), ts])
        self.check_videos(timestamps)
        self.check_stats()


def cmd_check(args: argparse.Namespace) -> int:
    root = Path(args.root)
    summary: dict[str, Any] = {"root": str(root), "codebase_version": None, "episodes": 0, "frames": 0,
                               "videos_checked": 0, "frames_decoded": 0}
    try:
        ds = Dataset(root)
        summary["codebase_version"] = ds.version
        checker = Checker(ds, args.decode_all)
        checker.run()
        violations = ds.violations
        summary.update(episodes=len(ds.episodes), frames=checker.data_rows, videos_checked=len(checker.probes),
                       frames_decoded=checker.frames_decoded)
        gaps = {rel: p.max_keyframe_gap for rel, p in checker.probes.items() if not p.error and p.max_keyframe_gap > 2}
        if gaps:  # not a violation: valid, but slow for lerobot's random access
            summary["notes"] = [f"{rel}: up to {gap} frames from one keyframe to the next (lerobot encodes g=2; "
                                f"its readers decode from the keyframe before every frame asked for)"
                                for rel, gap in sorted(gaps.items())]
        if args.expect_episodes is not None and len(ds.episodes) != args.expect_episodes:
            violations.append(f"{len(ds.episodes)} episodes, expected {args.expect_episodes}")
        if args.expect_frames is not None and checker.data_rows != args.expect_frames:
            violations.append(f"{checker.data_rows} frames, expected {args.expect_frames}")
    except Fatal as e:
        violations = [str(e)]
    summary["violations"] = violations[:MAX_VIOLATIONS]
    summary["violations_total"] = len(violations)
    print(json.dumps(summary))
    if violations:
        print(f"check_lerobot.py check {root}: {len(violations)} violations", file=sys.stderr)
        print("\n".join(violations[:MAX_VIOLATIONS]), file=sys.stderr)
        return 1
    return 0


# --------------------------------------------------------------------------------------------
# dump, mp4-sha
# --------------------------------------------------------------------------------------------


def json_value(value: Any) -> Any:
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return value
    if isinstance(value, (bytes, bytearray)):
        return {"sha256": hashlib.sha256(value).hexdigest(), "len": len(value)}
    if isinstance(value, list):
        return [json_value(v) for v in value]
    if isinstance(value, dict):
        return {k: json_value(v) for k, v in value.items()}
    return value


def cmd_dump(args: argparse.Namespace) -> int:
    root = Path(args.root)
    try:
        ds = Dataset(root)
    except Fatal as e:
        print(f"check_lerobot.py dump: {e}", file=sys.stderr)
        return 1
    if ds.v3:
        ep = next((ep for ep in ds.episodes if ep.episode_index == args.episode), None)
        files = [ep.data_file] if ep is not None else []
        files += sorted(p.relative_to(root).as_posix() for p in (root / "data").glob("*/*.parquet"))
    else:
        ep = next((ep for ep in ds.episodes if ep.episode_index == args.episode), None)
        files = [ep.data_file] if ep is not None else []
    chunks, arrow_type = [], None
    for rel in dict.fromkeys(files):
        path = root / rel
        if not path.is_file():
            continue
        table = pq.read_table(path, filters=[("episode_index", "=", args.episode)])
        if args.column not in table.column_names:
            print(f"check_lerobot.py dump: {rel} has no column {args.column!r} ({table.column_names})", file=sys.stderr)
            return 1
        if table.num_rows:
            chunks.append(table.column(args.column))
            arrow_type = str(table.schema.field(args.column).type)
            if ds.v3:  # an episode lives in one data file
                break
    if not chunks:
        print(f"check_lerobot.py dump: no rows of episode {args.episode}", file=sys.stderr)
        return 1
    values = [v for chunk in chunks for v in chunk.to_pylist()]
    print(json.dumps({"episode": args.episode, "column": args.column, "arrow_type": arrow_type,
                      "rows": len(values), "values": json_value(values)}, allow_nan=False))
    return 0


def cmd_mp4_sha(args: argparse.Namespace) -> int:
    root = Path(args.root)
    out = {}
    for path in sorted(root.rglob("*.mp4")):
        if path.is_file():
            digest = hashlib.sha256()
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    digest.update(block)
            out[path.relative_to(root).as_posix()] = digest.hexdigest()
    print(json.dumps(out, sort_keys=True))
    return 0


# --------------------------------------------------------------------------------------------


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("check", help="validate a dataset (format-lerobot.md §11)")
    p.add_argument("root")
    p.add_argument("--expect-episodes", type=int)
    p.add_argument("--expect-frames", type=int)
    p.add_argument("--decode-all", action="store_true", help="decode every frame, look frames up as lerobot does")
    p.set_defaults(run=cmd_check)
    p = sub.add_parser("dump", help="print one data column of one episode as JSON")
    p.add_argument("root")
    p.add_argument("--episode", type=int, required=True)
    p.add_argument("--column", required=True)
    p.set_defaults(run=cmd_dump)
    p = sub.add_parser("mp4-sha", help="sha256 of every .mp4 under ROOT")
    p.add_argument("root")
    p.set_defaults(run=cmd_mp4_sha)
    args = parser.parse_args()
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
