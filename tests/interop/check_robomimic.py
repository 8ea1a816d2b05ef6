#!/usr/bin/env python3
"""Independent h5py checks of the robomimic HDF5 files scizor-convert writes.

Why this exists: the Rust tests must not judge the Rust writer with the Rust reader alone.  This
script reads both files with h5py (what robomimic itself uses) and checks the contract of
/work/shared/reference/format-robomimic-hdf5.md section 7 plus the project's pruned-output contract.

Subcommands (exit 0 and one JSON object on stdout when everything holds; exit 1 and one violation per
line on stdout otherwise, each naming the demo and the key):

  compare A B
      Lossless comparison: the same groups, datasets and links; per dataset the same shape, HDF5 type
      (string kind and charset included), values (bit-exact, NaN == NaN), layout, chunks, filters
      (compression, compression_opts, shuffle, fletcher32, scaleoffset), fillvalue and maxshape; every
      attribute of every object with the same value, type and shape.

  check-prune SRC OUT --history H --horizon K
      OUT is a pruned rewrite of SRC: demos demo_0..demo_{n-1}, each carrying scizor_source_demo,
      scizor_source_start, scizor_source_end and a uint8 scizor_sample_mask.  Per-step data equals the
      source rows [start, end) bit-exactly with the same storage settings; per-episode data and
      attributes are copied; /data attributes copied except total (and LIBERO num_demos, which must
      equal the new demo count); masks are fixed-length byte strings that inherit the source demo's
      membership; every sample frame has its H-frame history and K-frame action chunk inside its
      segment; segments of one source demo do not overlap.

  check-mask SRC OUT
      OUT is a `--mode mask` output: identical to SRC except that every demo gained a uint8
      scizor_sample_mask of num_samples values in {0, 1}.

Run as:  target/venv/bin/python tests/interop/check_robomimic.py check-prune SRC OUT --history 10 --horizon 10
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import h5py
import numpy as np
from h5py import h5s, h5t

PER_CHUNK = frozenset({"max_sim", "max_sim_idx", "density", "density_idx"})
PER_EPISODE = frozenset({"src_demo_inds"})
NOT_PER_STEP = PER_CHUNK | PER_EPISODE  # names whose first dimension may coincide with num_samples
SAMPLE_MASK = "scizor_sample_mask"
SCIZOR_ATTRS = ("scizor_source_demo", "scizor_source_start", "scizor_source_end")
# /data attribute where scizor-convert records the settings of the run (a JSON string).
RUN_SETTINGS = frozenset({"scizor_settings"})
# Per-step datasets --mode mask may add next to scizor_sample_mask: the removal reason bits,
# and subop_score (the reference layout) when the source had none.
MASK_MODE_EXTRAS = ("scizor_removal_reason", "subop_score")
BLOCK_BYTES = 64 << 20  # read big datasets in row blocks so 1 GB files do not need 1 GB of RAM
MAX_DETAIL = 5  # frames listed per violation before summarising


class Report:
    """Collects violations instead of stopping at the first, so one run shows everything wrong."""

    def __init__(self) -> None:
        self.violations: list[str] = []

    def add(self, where: str, message: str) -> None:
        self.violations.append(f"{where}: {message}")

    @property
    def ok(self) -> bool:
        return not self.violations


# --------------------------------------------------------------------------------------------
# Types and values
# --------------------------------------------------------------------------------------------

_CLASS_NAMES = {
    h5t.INTEGER: "integer", h5t.FLOAT: "float", h5t.STRING: "string", h5t.COMPOUND: "compound",
    h5t.ENUM: "enum", h5t.ARRAY: "array", h5t.VLEN: "vlen", h5t.OPAQUE: "opaque",
    h5t.BITFIELD: "bitfield", h5t.REFERENCE: "reference", h5t.TIME: "time",
}
_STRPAD = {h5t.STR_NULLTERM: "nullterm", h5t.STR_NULLPAD: "nullpad", h5t.STR_SPACEPAD: "spacepad"}


def type_desc(tid) -> tuple:
    """A readable, comparable description of an HDF5 type; spells out string kind, charset, padding."""
    cls = tid.get_class()
    name = _CLASS_NAMES.get(cls, f"class{cls}")
    if cls == h5t.STRING:
        kind = "vlen" if tid.is_variable_str() else f"fixed({tid.get_size()})"
        cset = "utf-8" if tid.get_cset() == h5t.CSET_UTF8 else "ascii"
        return ("string", kind, cset, _STRPAD.get(tid.get_strpad(), "?"))
    if cls in (h5t.INTEGER, h5t.FLOAT, h5t.BITFIELD):
        order = "be" if tid.get_order() == h5t.ORDER_BE else "le"
        signed = ("signed" if tid.get_sign() == h5t.SGN_2 else "unsigned",) if cls == h5t.INTEGER else ()
        return (name, tid.get_size(), order) + signed
    try:
        numpy = str(tid.dtype)
    except (TypeError, ValueError):
        numpy = "?"
    return (name, tid.get_size(), numpy)


def fmt_type(desc: tuple) -> str:
    """'string vlen utf-8 nullterm', 'float 8 le', ... for messages."""
    return " ".join(str(x) for x in desc)


def types_equal(a_tid, b_tid) -> bool:
    """H5Tequal plus our description, so differences H5Tequal ignores still show up."""
    return type_desc(a_tid) == type_desc(b_tid) and a_tid == b_tid


def _uint_view(x: np.ndarray):
    """Same-size unsigned view of a float array, or None when numpy has no such integer."""
    kinds = {2: np.uint16, 4: np.uint32, 8: np.uint64}
    size = x.dtype.itemsize
    return x.view(kinds[size]) if size in kinds else None


def equal_elements(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Element-wise exact equality: identical bits, except that any NaN equals any NaN."""
    if a.dtype.kind == "c":
        parts = [equal_elements(a.real.copy(), b.real.copy()), equal_elements(a.imag.copy(), b.imag.copy())]
        return parts[0] & parts[1]
    if a.dtype.kind == "f":
        a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
        ua, ub = _uint_view(a), _uint_view(b)
        same = (ua == ub) if ua is not None else (a == b)
        return same | (np.isnan(a) & np.isnan(b))
    if a.dtype.kind == "O":
        flat = [_object_equal(x, y) for x, y in zip(a.ravel(), b.ravel())]
        return np.array(flat, dtype=bool).reshape(a.shape)
    ab = np.ascontiguousarray(a).view(np.uint8).reshape(a.shape + (-1,))
    bb = np.ascontiguousarray(b).view(np.uint8).reshape(b.shape + (-1,))
    return np.all(ab == bb, axis=-1)


def _object_equal(x, y) -> bool:
    """Variable-length elements: strings/bytes compare as values, sequences as exact arrays."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        return x.dtype == y.dtype and x.shape == y.shape and bool(np.all(equal_elements(x, y)))
    return type(x) is type(y) and x == y


def small_values_equal(x, y) -> bool:
    """Attribute values and fill values: same kind, shape, dtype and (NaN-aware) contents."""
    if isinstance(x, h5py.Empty) or isinstance(y, h5py.Empty):
        return isinstance(x, h5py.Empty) and isinstance(y, h5py.Empty) and x.dtype == y.dtype
    if isinstance(x, (str, bytes)) or isinstance(y, (str, bytes)):
        return type(x) is type(y) and x == y
    xa, ya = np.asarray(x), np.asarray(y)
    if xa.shape != ya.shape or xa.dtype != ya.dtype:
        return False
    return bool(np.all(equal_elements(xa, ya)))


def short(value, limit: int = 80) -> str:
    """A value cut to one readable line for messages."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------------------------
# Attributes
# --------------------------------------------------------------------------------------------


def read_attr(obj, name: str) -> dict:
    """Type, dataspace and value of one attribute (value None when h5py cannot read it)."""
    aid = obj.attrs.get_id(name)
    space = aid.get_space().get_simple_extent_type()
    record = {"type": type_desc(aid.get_type()), "tid": aid.get_type(), "space": space, "shape": aid.shape}
    try:
        record["value"] = obj.attrs[name]
    except (OSError, TypeError, ValueError) as exc:
        record["value"] = None
        record["error"] = str(exc)
    return record


def compare_attr(where: str, name: str, a_obj, b_obj, r: Report) -> None:
    """One attribute of two objects: type (string kind too), dataspace, shape and value."""
    a, b = read_attr(a_obj, name), read_attr(b_obj, name)
    if not types_equal(a["tid"], b["tid"]):
        r.add(where, f"attribute {name}: type {fmt_type(b['type'])}, expected {fmt_type(a['type'])}")
        return
    if a["space"] != b["space"] or a["shape"] != b["shape"]:
        r.add(where, f"attribute {name}: shape {b['shape']} (space {b['space']}), expected {a['shape']} (space {a['space']})")
        return
    if "error" in a or "error" in b:
        r.add(where, f"attribute {name}: unreadable ({a.get('error') or b.get('error')})")
        return
    if not small_values_equal(a["value"], b["value"]):
        r.add(where, f"attribute {name}: value {short(b['value'])}, expected {short(a['value'])}")


def compare_attrs(where: str, a_obj, b_obj, r: Report, skip=frozenset(), allow_extra=frozenset()) -> int:
    """Every attribute of a_obj must be on b_obj unchanged; b_obj may add only allow_extra names."""
    a_names, b_names = set(a_obj.attrs.keys()), set(b_obj.attrs.keys())
    for name in sorted(a_names - b_names - skip):
        r.add(where, f"attribute {name} missing")
    for name in sorted(b_names - a_names - skip - allow_extra):
        r.add(where, f"unexpected attribute {name}")
    common = sorted((a_names & b_names) - skip)
    for name in common:
        compare_attr(where, name, a_obj, b_obj, r)
    return len(common)


# --------------------------------------------------------------------------------------------
# Datasets
# --------------------------------------------------------------------------------------------


def storage(ds: h5py.Dataset) -> dict:
    """The storage settings a lossless copy must keep (h5py's view plus the raw filter pipeline)."""
    dcpl = ds.id.get_create_plist()
    filters = []
    for i in range(dcpl.get_nfilters()):
        code, _flags, values, _name = dcpl.get_filter(i)
        filters.append((code, tuple(values)))
    return {
        "layout": {0: "compact", 1: "contiguous", 2: "chunked", 3: "virtual"}.get(dcpl.get_layout(), dcpl.get_layout()),
        "chunks": ds.chunks,
        "compression": ds.compression,
        "compression_opts": ds.compression_opts,
        "shuffle": ds.shuffle,
        "fletcher32": ds.fletcher32,
        "scaleoffset": ds.scaleoffset,
        "maxshape": ds.maxshape,
        "filters": filters,
    }


def fillvalue(ds: h5py.Dataset):
    """The dataset's fill value, or a marker when h5py cannot express it (some vlen types)."""
    try:
        return ds.fillvalue
    except (OSError, TypeError, ValueError) as exc:
        return f"<unreadable: {exc}>"


def row_step(ds: h5py.Dataset) -> int:
    """Rows per read block, so each block stays near BLOCK_BYTES."""
    per_row = ds.dtype.itemsize * max(1, math.prod(ds.shape[1:]))
    return max(1, BLOCK_BYTES // per_row)


def compare_rows(where: str, a: h5py.Dataset, a_start: int, b: h5py.Dataset, n: int, r: Report) -> int:
    """b[0:n] must equal a[a_start:a_start+n] bit-exactly (NaN == NaN); returns bytes compared."""
    step = row_step(b)
    bad_rows, first_bad = 0, None
    for i in range(0, n, step):
        j = min(n, i + step)
        av, bv = a[a_start + i : a_start + j], b[i:j]
        eq = equal_elements(av, bv)
        row_ok = eq.reshape(len(eq), -1).all(axis=1) if eq.ndim > 1 else eq
        if not row_ok.all():
            bad = np.nonzero(~row_ok)[0]
            bad_rows += len(bad)
            if first_bad is None:
                k = int(bad[0])
                first_bad = (i + k, short(bv[k], 60), short(av[k], 60))
    if bad_rows:
        row, got, want = first_bad
        src_row = f" (source row {a_start + row})" if a_start else ""
        r.add(where, f"values differ in {bad_rows} of {n} rows; first at row {row}{src_row}: {got} != {want}")
    return n * b.dtype.itemsize * max(1, math.prod(b.shape[1:]))


def compare_values(where: str, a: h5py.Dataset, b: h5py.Dataset, r: Report) -> int:
    """Whole-dataset value comparison for datasets of equal shape and type."""
    if a.shape is None:  # null dataspace: no values
        return 0
    if a.ndim == 0:
        av, bv = a[()], b[()]
        if not bool(np.all(equal_elements(np.asarray(av), np.asarray(bv)))):
            r.add(where, f"value {short(bv)}, expected {short(av)}")
        return a.dtype.itemsize
    if a.size == 0:
        return 0
    return compare_rows(where, a, 0, b, a.shape[0], r)


def compare_dataset(where: str, a: h5py.Dataset, b: h5py.Dataset, r: Report) -> int:
    """Lossless comparison of two datasets: type, shape, storage, fill value, values, attributes."""
    if not types_equal(a.id.get_type(), b.id.get_type()):
        r.add(where, f"type {fmt_type(type_desc(b.id.get_type()))}, expected {fmt_type(type_desc(a.id.get_type()))}")
        return 0
    if a.shape != b.shape:
        r.add(where, f"shape {b.shape}, expected {a.shape}")
        return 0
    sa, sb = storage(a), storage(b)
    for key in sa:
        if sa[key] != sb[key]:
            r.add(where, f"{key} {sb[key]!r}, expected {sa[key]!r}")
    fa, fb = fillvalue(a), fillvalue(b)
    if not small_values_equal(fa, fb):
        r.add(where, f"fillvalue {short(fb)}, expected {short(fa)}")
    return compare_values(where, a, b, r)


# --------------------------------------------------------------------------------------------
# compare
# --------------------------------------------------------------------------------------------


def walk(f: h5py.File) -> dict:
    """Every link in the file: path -> (kind, detail); soft and external links are not followed."""
    entries = {"/": ("group", None)}

    def visit(name, link):
        path = "/" + name
        if isinstance(link, h5py.SoftLink):
            entries[path] = ("softlink", link.path)
        elif isinstance(link, h5py.ExternalLink):
            entries[path] = ("extlink", (link.filename, link.path))
        else:
            obj = f.get(name)
            kind = "group" if isinstance(obj, h5py.Group) else "dataset" if isinstance(obj, h5py.Dataset) else "datatype"
            entries[path] = (kind, None)

    f.visititems_links(visit)
    return entries


def compare_files(a_path: str, b_path: str, r: Report, allow_extra=lambda path: False, skip=lambda path: False) -> dict:
    """Lossless tree comparison; allow_extra(path) names objects only B may have, skip(path) ignores one."""
    stats = {"groups": 0, "datasets": 0, "attributes": 0, "bytes_compared": 0}
    with h5py.File(a_path, "r") as fa, h5py.File(b_path, "r") as fb:
        if fa.userblock_size != fb.userblock_size:
            r.add("/", f"userblock size {fb.userblock_size}, expected {fa.userblock_size}")
        ea, eb = walk(fa), walk(fb)
        for path in sorted(set(ea) - set(eb)):
            if not skip(path):
                r.add(path, f"{ea[path][0]} missing")
        for path in sorted(set(eb) - set(ea)):
            if not allow_extra(path) and not skip(path):
                r.add(path, f"unexpected {eb[path][0]}")
        for path in sorted(set(ea) & set(eb)):
            if skip(path):
                continue
            if ea[path] != eb[path]:
                r.add(path, f"{eb[path][0]} {eb[path][1] or ''}, expected {ea[path][0]} {ea[path][1] or ''}".strip())
                continue
            kind = ea[path][0]
            if kind not in ("group", "dataset", "datatype"):
                continue
            a_obj, b_obj = fa[path], fb[path]
            allowed = {name for name in b_obj.attrs.keys() if allow_extra(f"{path}@{name}")}
            stats["attributes"] += compare_attrs(path, a_obj, b_obj, r, allow_extra=frozenset(allowed))
            if kind == "dataset":
                stats["datasets"] += 1
                stats["bytes_compared"] += compare_dataset(path, a_obj, b_obj, r)
            elif kind == "group":
                stats["groups"] += 1
    return stats


def cmd_compare(args) -> tuple:
    r = Report()
    stats = compare_files(args.a, args.b, r)
    return r, {"check": "compare", "a": args.a, "b": args.b, **stats}


# --------------------------------------------------------------------------------------------
# check-prune
# --------------------------------------------------------------------------------------------


def demo_number(name: str):
    """int(name[5:]) as robomimic sorts demos, or None for a name robomimic would crash on."""
    if not name.startswith("demo_"):
        return None
    try:
        return int(name[5:])
    except ValueError:
        return None


def scalar_attr(where: str, obj, name: str, r: Report, kind: str):
    """Read a scalar attribute of the expected kind ('int64' or 'str'); report and return None if not."""
    if name not in obj.attrs:
        r.add(where, f"attribute {name} missing")
        return None
    rec = read_attr(obj, name)
    if rec["space"] != h5s.SCALAR:
        r.add(where, f"attribute {name} must be a scalar, has shape {rec['shape']}")
        return None
    value = rec["value"]
    if kind == "str":
        if rec["type"][:3] != ("string", "vlen", "utf-8"):
            r.add(where, f"attribute {name}: type {fmt_type(rec['type'])}, expected a variable-length UTF-8 string")
        return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)
    if kind == "int64" and rec["type"] != ("integer", 8, "le", "signed"):
        r.add(where, f"attribute {name}: type {fmt_type(rec['type'])}, expected int64")
    if rec["type"][0] != "integer":
        return None
    return int(value)


def read_names(ds) -> list:
    """Demo names of a mask dataset, decoded like robomimic does (.decode('utf-8'))."""
    values = ds[()]
    return [v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v) for v in np.atleast_1d(values)]


class Segment:
    """One output demo and the source frame range it was cut from."""

    def __init__(self, name, source, start, end, mask, length):
        self.name, self.source, self.start, self.end = name, source, start, end
        self.mask, self.source_len = mask, length

    @property
    def where(self) -> str:
        return f"{self.name} (source {self.source} [{self.start}, {self.end}))"


def is_per_step(name: str, ds: h5py.Dataset, length: int) -> bool:
    """format-robomimic-hdf5.md section 7: first dimension == num_samples, minus the deny list."""
    return name not in NOT_PER_STEP and ds.shape is not None and ds.ndim >= 1 and ds.shape[0] == length


def check_sliced(where: str, src: h5py.Dataset, out: h5py.Dataset, seg: Segment, r: Report) -> int:
    """A per-step dataset: rows [start, end) of the source, same type, chunking (dim 0 may be clamped)
    and filters, same attributes."""
    n = seg.end - seg.start
    if not types_equal(src.id.get_type(), out.id.get_type()):
        r.add(where, f"type {fmt_type(type_desc(out.id.get_type()))}, expected {fmt_type(type_desc(src.id.get_type()))}")
        return 0
    expected_shape = (n,) + src.shape[1:]
    if out.shape != expected_shape:
        r.add(where, f"shape {out.shape}, expected {expected_shape}")
        return 0
    if src.chunks is None:
        if out.chunks is not None:
            r.add(where, f"chunks {out.chunks}, expected contiguous like the source")
    elif out.chunks is None or out.chunks[1:] != src.chunks[1:] or out.chunks[0] not in {src.chunks[0], min(src.chunks[0], n)}:
        r.add(where, f"chunks {out.chunks}, expected {src.chunks} (first dimension may be clamped to {n})")
    for key in ("compression", "compression_opts", "shuffle", "fletcher32", "scaleoffset"):
        a, b = getattr(src, key), getattr(out, key)
        if a != b:
            r.add(where, f"{key} {b!r}, expected {a!r}")
    if out.maxshape[1:] != src.maxshape[1:] or (out.maxshape[0] is not None and out.maxshape[0] < n):
        r.add(where, f"maxshape {out.maxshape}, expected dimension 0 None or >= {n} and then {src.maxshape[1:]}")
    compare_attrs(where, src, out, r)
    return compare_rows(where, src, seg.start, out, n, r)


def check_per_chunk(where: str, name: str, out: h5py.Dataset, grp: h5py.Group, n: int, r: Report) -> None:
    """Dropping max_sim & co. is fine; if kept they must have been recomputed for the new frame range."""
    if not name.endswith("_idx"):
        idx_name = name + "_idx"
        if idx_name not in grp:
            r.add(where, f"kept without {idx_name}")
        elif out.shape[:1] != grp[idx_name].shape[:1]:
            r.add(where, f"{out.shape[0]} rows but {idx_name} has {grp[idx_name].shape[0]}")
        return
    idx = out[()]
    if idx.ndim != 2 or idx.shape[1] != 2:
        r.add(where, f"shape {idx.shape}, expected (n_chunks, 2)")
    elif len(idx) and (idx.min() < 0 or idx.max() > n or np.any(idx[:, 0] >= idx[:, 1])):
        r.add(where, f"rows must be [start, end) inside the demo's {n} frames (source rows copied unchanged?)")


def check_group_contents(where: str, src: h5py.Group, out: h5py.Group, seg: Segment, r: Report, rel: str, stats: dict) -> None:
    """Recursively: per-step datasets sliced, per-episode datasets copied, per-chunk ones dropped or redone."""
    top = rel == ""
    for name in src.keys():
        key = rel + name
        s_obj = src.get(name)
        if top and name == SAMPLE_MASK:
            continue  # a source that was itself masked: its mask is replaced by the new one
        if name not in out:
            if not (isinstance(s_obj, h5py.Dataset) and name in PER_CHUNK):
                r.add(where, f"{key} missing")
            continue
        o_obj = out.get(name)
        if isinstance(s_obj, h5py.Group):
            if not isinstance(o_obj, h5py.Group):
                r.add(where, f"{key} should be a group")
                continue
            compare_attrs(f"{where}: {key}", s_obj, o_obj, r)
            check_group_contents(where, s_obj, o_obj, seg, r, key + "/", stats)
        elif isinstance(s_obj, h5py.Dataset):
            if not isinstance(o_obj, h5py.Dataset):
                r.add(where, f"{key} should be a dataset")
            elif name in PER_CHUNK:
                check_per_chunk(f"{where}: {key}", name, o_obj, out, seg.end - seg.start, r)
            elif is_per_step(name, s_obj, seg.source_len):
                stats["per_step_datasets"] += 1
                stats["bytes_compared"] += check_sliced(f"{where}: {key}", s_obj, o_obj, seg, r)
            else:
                stats["per_episode_datasets"] += 1
                stats["bytes_compared"] += compare_dataset(f"{where}: {key}", s_obj, o_obj, r)
                compare_attrs(f"{where}: {key}", s_obj, o_obj, r)
    for name in out.keys():
        if name not in src and not (top and name == SAMPLE_MASK):
            r.add(where, f"unexpected {rel + name}")


def check_sample_mask(where: str, grp: h5py.Group, n: int, r: Report):
    """scizor_sample_mask: uint8, one value per step, only 0 and 1; returns the array or None."""
    if SAMPLE_MASK not in grp or not isinstance(grp[SAMPLE_MASK], h5py.Dataset):
        r.add(where, f"{SAMPLE_MASK} missing")
        return None
    ds = grp[SAMPLE_MASK]
    desc = type_desc(ds.id.get_type())
    if desc[:2] != ("integer", 1) or desc[-1] != "unsigned":
        r.add(where, f"{SAMPLE_MASK}: type {fmt_type(desc)}, expected uint8")
    if ds.shape != (n,):
        r.add(where, f"{SAMPLE_MASK}: shape {ds.shape}, expected ({n},)")
        return None
    mask = ds[()]
    bad = np.nonzero((mask != 0) & (mask != 1))[0]
    if len(bad):
        r.add(where, f"{SAMPLE_MASK}: values other than 0/1 at frames {bad[:MAX_DETAIL].tolist()}")
    return mask.astype(bool)


def check_windows(seg: Segment, history: int, horizon: int, r: Report) -> None:
    """Every sample frame s sees [max(0, s-H+1), min(L, s+K)) of its source demo inside the segment."""
    t = np.nonzero(seg.mask)[0]
    s = seg.start + t
    lo = np.maximum(0, s - history + 1)
    hi = np.minimum(seg.source_len, s + horizon)
    bad = np.nonzero((lo < seg.start) | (hi > seg.end))[0]
    if len(bad):
        examples = ", ".join(f"t={t[i]} (source {s[i]} needs [{lo[i]}, {hi[i]}))" for i in bad[:MAX_DETAIL])
        more = f" and {len(bad) - MAX_DETAIL} more" if len(bad) > MAX_DETAIL else ""
        r.add(seg.where, f"{SAMPLE_MASK}: {len(bad)} sample frames lack history/horizon inside the segment: {examples}{more}")


def unneeded_context(seg: Segment, history: int, horizon: int) -> int:
    """Context frames no sample of the segment looks at (wasteful, not wrong): reported, not failed."""
    n = len(seg.mask)
    needed = np.zeros(n + 1, dtype=np.int64)
    for t in np.nonzero(seg.mask)[0]:
        s = seg.start + t
        lo = max(0, s - history + 1) - seg.start
        hi = min(seg.source_len, s + horizon) - seg.start
        needed[max(0, lo)] += 1
        needed[min(n, hi)] -= 1
    covered = np.cumsum(needed[:n]) > 0
    return int(np.sum(~covered & ~seg.mask))


def check_segment(name: str, grp, sdata: h5py.Group, args, r: Report, stats: dict):
    """All checks of one output demo; returns its Segment when the provenance attributes are usable."""
    if not isinstance(grp, h5py.Group):
        r.add(name, "is not a group")
        return None
    source = scalar_attr(name, grp, "scizor_source_demo", r, "str")
    start = scalar_attr(name, grp, "scizor_source_start", r, "int64")
    end = scalar_attr(name, grp, "scizor_source_end", r, "int64")
    n = scalar_attr(name, grp, "num_samples", r, "int")
    if None in (source, start, end, n):
        return None
    if source not in sdata or not isinstance(sdata[source], h5py.Group):
        r.add(name, f"scizor_source_demo {source!r} is not a demo of the source file")
        return None
    sgrp = sdata[source]
    length = int(sgrp.attrs["num_samples"])
    where = f"{name} (source {source} [{start}, {end}))"
    if not 0 <= start < end <= length:
        r.add(where, f"source range outside the source demo's {length} frames or empty")
        return None
    if n != end - start or n < 1:
        r.add(where, f"num_samples {n}, expected end - start = {end - start} (>= 1)")
        return None
    if not types_equal(sgrp.attrs.get_id("num_samples").get_type(), grp.attrs.get_id("num_samples").get_type()):
        r.add(where, "attribute num_samples: type differs from the source's")
    compare_attrs(where, sgrp, grp, r, skip=frozenset({"num_samples", *SCIZOR_ATTRS}), allow_extra=frozenset(SCIZOR_ATTRS))
    mask = check_sample_mask(where, grp, n, r)
    if mask is None:
        return None
    seg = Segment(name, source, start, end, mask, length)
    if not mask.any():
        r.add(where, f"{SAMPLE_MASK} has no sample frame (a segment made only of context)")
    check_group_contents(where, sgrp, grp, seg, r, "", stats)
    check_windows(seg, args.history, args.horizon, r)
    return seg


def check_demo_names(names: list, r: Report) -> list:
    """Output demos must be exactly demo_0..demo_{n-1}; returns them in integer order."""
    numbered = []
    for name in names:
        k = demo_number(name)
        if k is None:
            r.add(f"/data/{name}", "not a demo_<int> name (robomimic sorts by int(name[5:]))")
        else:
            numbered.append((k, name))
    numbered.sort()
    if [k for k, _ in numbered] != list(range(len(numbered))):
        missing = sorted(set(range(len(numbered))) - {k for k, _ in numbered})
        r.add("/data", f"demos must be demo_0..demo_{len(numbered) - 1}; missing {['demo_%d' % k for k in missing[:MAX_DETAIL]]}")
    return [name for _, name in numbered]


def check_overlaps(segments: list, r: Report) -> None:
    """Segments cut from the same source demo must not share frames."""
    by_source: dict = {}
    for seg in segments:
        by_source.setdefault(seg.source, []).append(seg)
    for segs in by_source.values():
        segs.sort(key=lambda s: s.start)
        for a, b in zip(segs, segs[1:]):
            if b.start < a.end:
                r.add(b.where, f"overlaps {a.where}")


def check_file_attrs(sdata: h5py.Group, odata: h5py.Group, segments_total: int, n_demos: int, r: Report) -> None:
    """/data attributes: copied verbatim except total (= sum of num_samples) and LIBERO num_demos."""
    compare_attrs("/data", sdata, odata, r, skip=frozenset({"total", "num_demos"}), allow_extra=RUN_SETTINGS)
    for name, expected in (("total", segments_total), ("num_demos", n_demos)):
        if name not in sdata.attrs:
            if name in odata.attrs:
                r.add("/data", f"unexpected attribute {name}")
            continue
        if name not in odata.attrs:
            r.add("/data", f"attribute {name} missing")
            continue
        rec, src_rec = read_attr(odata, name), read_attr(sdata, name)
        if rec["type"] != src_rec["type"] or rec["space"] != src_rec["space"]:
            r.add("/data", f"attribute {name}: type {fmt_type(rec['type'])} {rec['shape']}, expected {fmt_type(src_rec['type'])} {src_rec['shape']}")
        elif rec["type"][0] == "integer" and int(np.asarray(rec["value"]).ravel()[0]) != expected:
            r.add("/data", f"attribute {name} = {rec['value']}, expected {expected}")


def check_masks(src: h5py.File, out: h5py.File, segments: list, out_names: set, r: Report) -> dict:
    """Masks list only output demos, as fixed-length byte strings, and inherit source membership."""
    smask, omask = src.get("mask"), out.get("mask")
    if smask is None:
        if omask is not None and len(omask):
            r.add("/mask", "output has filter keys but the source has none")
        return {}
    if omask is None:
        r.add("/mask", "missing (the source has filter keys)")
        return {}
    compare_attrs("/mask", smask, omask, r)
    counts, members = {}, {}
    for key in sorted(set(smask.keys()) - set(omask.keys())):
        r.add(f"/mask/{key}", "filter key missing")
    for key in sorted(set(omask.keys()) - set(smask.keys())):
        r.add(f"/mask/{key}", "unexpected filter key (not in the source)")
    for key in sorted(set(smask.keys()) & set(omask.keys())):
        where = f"/mask/{key}"
        ds = omask[key]
        if not isinstance(ds, h5py.Dataset):
            r.add(where, "is not a dataset")
            continue
        desc = type_desc(ds.id.get_type())
        if desc[0] != "string" or desc[1] == "vlen" or desc[2] != "ascii":
            r.add(where, f"type {fmt_type(desc)}, expected fixed-length ASCII byte strings (np.array(names, dtype='S'))")
        if ds.ndim != 1:
            r.add(where, f"shape {ds.shape}, expected 1-D")
            continue
        names = read_names(ds)
        if len(set(names)) != len(names):
            r.add(where, "lists a demo more than once")
        for name in sorted(set(names) - out_names):
            r.add(where, f"names {name}, which is not an output demo")
        src_members = set(read_names(smask[key]))
        expected = {seg.name for seg in segments if seg.source in src_members}
        for name in sorted(expected - set(names), key=lambda x: demo_number(x) or 0):
            seg = next(s for s in segments if s.name == name)
            r.add(where, f"lacks {seg.where}, whose source demo is in the source's {key}")
        known = {seg.name: seg for seg in segments}  # demos whose provenance failed are reported already
        for name in sorted((set(names) & set(known)) - expected, key=lambda x: demo_number(x) or 0):
            r.add(where, f"lists {known[name].where}, whose source demo is not in the source's {key}")
        counts[key] = len(names)
        members[key] = set(names)
    if "train" in members and "valid" in members and members["train"] & members["valid"]:
        both = sorted(members["train"] & members["valid"], key=lambda x: demo_number(x) or 0)
        r.add("/mask", f"train and valid share {both[:MAX_DETAIL]}")
    return counts


def cmd_check_prune(args) -> tuple:
    r = Report()
    stats = {"per_step_datasets": 0, "per_episode_datasets": 0, "bytes_compared": 0}
    with h5py.File(args.src, "r") as src, h5py.File(args.out, "r") as out:
        if "data" not in out:
            r.add("/data", "missing")
            return r, {}
        sdata, odata = src["data"], out["data"]
        for key in sorted(set(src.keys()) ^ set(out.keys())):
            r.add(f"/{key}", "top-level object only in " + ("the source" if key in src else "the output"))
        compare_attrs("/", src, out, r)
        names = check_demo_names(list(odata.keys()), r)
        segments = [seg for name in names if (seg := check_segment(name, odata[name], sdata, args, r, stats))]
        lengths = [int(odata[name].attrs["num_samples"]) for name in names if "num_samples" in odata[name].attrs]
        check_file_attrs(sdata, odata, sum(lengths), len(names), r)
        check_overlaps(segments, r)
        mask_counts = check_masks(src, out, segments, set(names), r)
        samples = int(sum(seg.mask.sum() for seg in segments))
        frames = int(sum(len(seg.mask) for seg in segments))
        info = {
            "check": "check-prune",
            "src": args.src,
            "out": args.out,
            "history": args.history,
            "horizon": args.horizon,
            "demos": len(names),
            "source_demos": len(sdata.keys()),
            "source_demos_used": len({seg.source for seg in segments}),
            "source_frames": int(sum(int(sdata[k].attrs["num_samples"]) for k in sdata.keys() if "num_samples" in sdata[k].attrs)),
            "frames": frames,
            "samples": samples,
            "context_frames": frames - samples,
            "unneeded_context_frames": int(sum(unneeded_context(seg, args.history, args.horizon) for seg in segments)),
            "mask_keys": mask_counts,
            **stats,
        }
    return r, info


# --------------------------------------------------------------------------------------------
# check-mask
# --------------------------------------------------------------------------------------------


def is_mask_path(path: str, demo_names: set) -> bool:
    """What --mode mask may add: /data/<demo>/scizor_sample_mask (and the removal reasons, and
    subop_score where the source had none) of a source demo, and /data@scizor_settings."""
    if path == "/data@scizor_settings":
        return True
    parts = path.strip("/").split("/")
    return (len(parts) == 3 and parts[0] == "data" and parts[1] in demo_names
            and parts[2] in (SAMPLE_MASK,) + MASK_MODE_EXTRAS)


def cmd_check_mask(args) -> tuple:
    r = Report()
    with h5py.File(args.src, "r") as src:
        demos = sorted(src["data"].keys(), key=lambda x: (demo_number(x) is None, demo_number(x) or 0, x))
        lengths = {d: int(src["data"][d].attrs["num_samples"]) for d in demos}
    names = set(demos)
    rewritten = lambda p: is_mask_path(p, names) and not p.endswith("/subop_score")
    stats = compare_files(args.src, args.out, r, allow_extra=lambda p: is_mask_path(p, names), skip=rewritten)
    zeros = ones = 0
    per_demo = {}
    with h5py.File(args.out, "r") as out:
        for demo in demos:
            where = f"{demo}"
            if demo not in out.get("data", {}):
                continue  # already reported by the comparison
            mask = check_sample_mask(where, out["data"][demo], lengths[demo], r)
            if mask is None:
                continue
            z = int((~mask).sum())
            zeros, ones = zeros + z, ones + int(mask.sum())
            per_demo[demo] = z
    info = {"check": "check-mask", "src": args.src, "out": args.out, "demos": len(demos), "frames": zeros + ones,
            "samples": ones, "zeros": zeros, "demos_with_zeros": sum(1 for z in per_demo.values() if z),
            "fully_masked_demos": sum(1 for d, z in per_demo.items() if z == lengths[d]), **stats}
    return r, info


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("compare", help="lossless comparison of two HDF5 files")
    p.add_argument("a", help="reference file")
    p.add_argument("b", help="file that must equal the reference")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("check-prune", help="check a pruned output against its source")
    p.add_argument("src")
    p.add_argument("out")
    p.add_argument("--history", type=positive, required=True, help="H: observation frames a sample looks back (1 = itself)")
    p.add_argument("--horizon", type=positive, required=True, help="K: action-chunk length (1 = its own action)")
    p.set_defaults(func=cmd_check_prune)
    p = sub.add_parser("check-mask", help="check a --mode mask output against its source")
    p.add_argument("src")
    p.add_argument("out")
    p.set_defaults(func=cmd_check_mask)
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        report, info = args.func(args)
    except OSError as exc:  # unreadable or missing file: a failed check, not a crash
        print(f"{getattr(exc, 'filename', None) or 'file'}: cannot read: {exc}")
        return 1
    if not report.ok:
        for line in report.violations:
            print(line)
        print(f"{len(report.violations)} violation(s)", file=sys.stderr)
        return 1
    print(json.dumps(info, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
