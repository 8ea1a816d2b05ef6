"""Prints nothing and exits 0 when two HDF5 files hold the same groups, datasets (values,
dtypes, shapes) and attributes; else prints the first difference and exits 1.

Usage: python h5_same.py A.hdf5 B.hdf5 [--ignore-attribute NAME]...
"""
import sys

import h5py
import numpy as np


IGNORED = {sys.argv[i + 1] for i, a in enumerate(sys.argv) if a == "--ignore-attribute"}


def same_attrs(a, b, path):
    keys_a = sorted(k for k in a.attrs.keys() if k not in IGNORED)
    keys_b = sorted(k for k in b.attrs.keys() if k not in IGNORED)
    if keys_a != keys_b:
        return f"{path}: attributes {keys_a} against {keys_b}"
    for k in keys_a:
        x, y = a.attrs[k], b.attrs[k]
        if not np.array_equal(np.asarray(x), np.asarray(y)):
            return f"{path}: attribute {k}: {x!r} against {y!r}"
    return None


def compare(a, b, path="/"):
    diff = same_attrs(a, b, path)
    if diff:
        return diff
    if isinstance(a, h5py.Dataset):
        if not isinstance(b, h5py.Dataset):
            return f"{path}: dataset against group"
        if a.dtype != b.dtype or a.shape != b.shape:
            return f"{path}: {a.dtype} {a.shape} against {b.dtype} {b.shape}"
        x, y = a[()], b[()]
        floating = np.issubdtype(a.dtype, np.floating)
        if not np.array_equal(x, y, equal_nan=floating):
            return f"{path}: values differ"
        return None
    if sorted(a.keys()) != sorted(b.keys()):
        return f"{path}: members {sorted(a.keys())} against {sorted(b.keys())}"
    for k in a.keys():
        diff = compare(a[k], b[k], f"{path.rstrip('/')}/{k}")
        if diff:
            return diff
    return None


with h5py.File(sys.argv[1], "r") as a, h5py.File(sys.argv[2], "r") as b:
    found = compare(a, b)
if found:
    print(found)
    sys.exit(1)
