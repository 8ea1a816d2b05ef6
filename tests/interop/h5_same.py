"""Prints nothing and exits 0 when two HDF5 files hold the same groups, datasets (values,
dtypes, shapes) and attributes; else prints the first difference and exits 1.

Usage: python h5_same.py A.hdf5 B.hdf5
"""
import sys

import h5py
import numpy as np


def same_attrs(a, b, path):
    if sorted(a.attrs.keys()) != sorted(b.attrs.keys()):
        return f"{path}: attributes {sorted(a.attrs.keys())} against {sorted(b.attrs.keys())}"
    for k in a.attrs.keys():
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
