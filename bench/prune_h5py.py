#!/usr/bin/env python3
"""The h5py script a robomimic user would otherwise write to cut a dataset into kept segments.

Why this exists: it is the baseline scizor-convert's Rust `prune` is benchmarked against, and an
independent second implementation of the same cut, so tests/interop/check_robomimic.py check-prune
can be validated on an output the Rust code did not write.

It replays a plan written by `scizor-convert prune --plan-out PLAN.json`:

  {"segments": [{"output": "demo_0", "source": "demo_3", "start": 10, "end": 57,
                 "sample_mask": [1, 1, 0, ...]}, ...]}      (in output order)

For each segment it creates the output demo, copies the demo's attributes, slices every per-step
dataset (first dimension == num_samples, recursing into groups, minus a deny list of per-chunk and
per-episode names) to [start, end) with the source's chunking (dimension 0 clamped to the segment
length), compression, compression_opts, shuffle and fletcher32, copies per-episode datasets with
h5py's copy, drops the SCIZOR per-chunk scores (their rows index the source demo), and writes
num_samples, scizor_source_demo / _start / _end and scizor_sample_mask.  /data attributes are copied
with total (and LIBERO's num_demos) updated, and every /mask key is rebuilt as
np.array(names, dtype='S') listing the segments whose source demo was in the key.

Usage:  prune_h5py.py SRC OUT --plan PLAN.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import h5py
import numpy as np

PER_CHUNK = frozenset({"max_sim", "max_sim_idx", "density", "density_idx"})  # dropped: rows index the source
PER_EPISODE = frozenset({"src_demo_inds"})  # copied whole
SAMPLE_MASK = "scizor_sample_mask"
SCIZOR_ATTRS = ("scizor_source_demo", "scizor_source_start", "scizor_source_end")


def copy_attrs(src, dst, skip=()) -> None:
    """Copy attributes with their exact stored type (string kind and charset included)."""
    for name in src.attrs:
        if name in skip:
            continue
        aid = src.attrs.get_id(name)
        value = src.attrs[name]
        if isinstance(value, h5py.Empty):
            dst.attrs.create(name, value)
        else:
            dst.attrs.create(name, value, shape=aid.shape, dtype=aid.dtype)


def set_int_like(obj, name: str, value: int, like) -> None:
    """Write an integer attribute with the dtype the source used for it (int64 when absent)."""
    dtype = like.attrs.get_id(name).dtype if name in like.attrs else np.int64
    obj.attrs.create(name, value, dtype=dtype)


def is_per_step(name: str, ds: h5py.Dataset, length: int) -> bool:
    """format-robomimic-hdf5.md section 7: per-step means first dimension == num_samples."""
    return name not in PER_CHUNK | PER_EPISODE and ds.shape is not None and ds.ndim >= 1 and ds.shape[0] == length


def slice_dataset(src: h5py.Dataset, dst_group: h5py.Group, name: str, start: int, end: int) -> None:
    """Rows [start, end) with the source's storage settings; HDF5 needs chunk dims <= fixed dims."""
    n = end - start
    chunks = None if src.chunks is None else (min(src.chunks[0], n),) + src.chunks[1:]
    maxshape = None if src.maxshape[0] is not None else (None,) + src.maxshape[1:]
    out = dst_group.create_dataset(
        name,
        data=src[start:end],
        dtype=src.dtype,
        chunks=chunks,
        maxshape=maxshape,
        compression=src.compression,
        compression_opts=src.compression_opts,
        shuffle=src.shuffle,
        fletcher32=src.fletcher32,
    )
    copy_attrs(src, out)


def copy_group(src: h5py.Group, dst: h5py.Group, start: int, end: int, length: int) -> None:
    """Recursively slice per-step data, copy per-episode data, drop per-chunk scores."""
    for name, obj in src.items():
        if isinstance(obj, h5py.Group):
            sub = dst.create_group(name)
            copy_attrs(obj, sub)
            copy_group(obj, sub, start, end, length)
        elif name in PER_CHUNK or (dst.name.count("/") == 2 and name == SAMPLE_MASK):
            continue
        elif is_per_step(name, obj, length):
            slice_dataset(obj, dst, name, start, end)
        else:
            src.copy(obj, dst, name=name)


def write_segment(sdata: h5py.Group, odata: h5py.Group, seg: dict) -> int:
    """One output demo from one plan segment; returns its length."""
    src = sdata[seg["source"]]
    start, end = int(seg["start"]), int(seg["end"])
    length = int(src.attrs["num_samples"])
    mask = np.asarray(seg["sample_mask"], dtype=np.uint8)
    if not 0 <= start < end <= length or len(mask) != end - start:
        raise SystemExit(f"{seg['output']}: bad segment {seg['source']} [{start}, {end}) with {len(mask)} mask values")
    dst = odata.create_group(seg["output"])
    copy_attrs(src, dst, skip=("num_samples",) + SCIZOR_ATTRS)
    set_int_like(dst, "num_samples", end - start, src)
    dst.attrs["scizor_source_demo"] = seg["source"]
    dst.attrs["scizor_source_start"] = np.int64(start)
    dst.attrs["scizor_source_end"] = np.int64(end)
    copy_group(src, dst, start, end, length)
    dst.create_dataset(SAMPLE_MASK, data=mask)
    return end - start


def rebuild_masks(src: h5py.File, out: h5py.File, segments: list) -> None:
    """Each segment inherits its source demo's filter keys, written the way robomimic writes them."""
    if "mask" not in src:
        return
    smask = src["mask"]
    omask = out.create_group("mask")
    copy_attrs(smask, omask)
    for key in smask:
        members = {v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in np.atleast_1d(smask[key][()])}
        names = [seg["output"] for seg in segments if seg["source"] in members]
        omask.create_dataset(key, data=np.array(names, dtype="S"))


def prune(src_path: str, out_path: str, plan: dict) -> tuple:
    """Write OUT from SRC and the plan; returns (demos, frames)."""
    segments = plan["segments"]
    with h5py.File(src_path, "r") as src, h5py.File(out_path, "w") as out:
        copy_attrs(src, out)
        sdata = src["data"]
        odata = out.create_group("data")
        copy_attrs(sdata, odata, skip=("total", "num_demos"))
        total = sum(write_segment(sdata, odata, seg) for seg in segments)
        set_int_like(odata, "total", total, sdata)
        if "num_demos" in sdata.attrs:
            set_int_like(odata, "num_demos", len(segments), sdata)
        rebuild_masks(src, out, segments)
    return len(segments), total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("src", help="source robomimic HDF5 file")
    parser.add_argument("out", help="pruned output file (overwritten)")
    parser.add_argument("--plan", required=True, help="PLAN.json from `scizor-convert prune --plan-out`")
    args = parser.parse_args(argv)
    with open(args.plan, encoding="utf-8") as fh:
        plan = json.load(fh)
    t0 = time.monotonic()
    demos, frames = prune(args.src, args.out, plan)
    print(json.dumps({"out": args.out, "demos": demos, "frames": frames, "seconds": round(time.monotonic() - t0, 3)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
