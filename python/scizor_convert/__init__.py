"""scizor-convert from Python: each function runs the bundled `scizor-convert` binary with
``--json`` and returns what it prints as a dict, so a notebook sees exactly what the command line
reports. Options are keyword arguments named as the flags (``subop_remove=0.2`` is
``--subop-remove 0.2``; ``True`` is a bare flag; a list repeats the flag).

    import scizor_convert as sc
    sc.info("demos.hdf5")["episodes"]
    sc.prune("demos.hdf5", "curated.hdf5", trim_idle=True, no_scores=True)
    sc.split("demos.hdf5", "split.hdf5", val=0.1, seed=0)
    table = sc.read_scores("scores.parquet")   # a pyarrow Table
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from typing import Any

__all__ = ["ScizorError", "binary", "info", "validate", "convert", "score", "prune", "split", "read_scores"]


class ScizorError(RuntimeError):
    """The command failed: its exit status and what it wrote on stderr (file, episode, key)."""

    def __init__(self, status: int, message: str):
        super().__init__(message.strip() or f"scizor-convert exited with {status}")
        self.status = status


def binary() -> str:
    """The scizor-convert binary this package installed (its scripts folder), else one on PATH."""
    name = "scizor-convert"
    for folder in (sysconfig.get_path("scripts"), os.path.dirname(sys.executable)):
        candidate = os.path.join(folder, name)
        if os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which(name)
    if found is None:
        raise ScizorError(127, f"{name} not found beside {sys.executable} nor on PATH")
    return found


def _flags(options: dict[str, Any]) -> list[str]:
    args: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            args.append(flag)
        elif isinstance(value, (list, tuple)):
            for item in value:
                args += [flag, str(item)]
        else:
            args += [flag, str(value)]
    return args


def _run(command: str, positional: list[str], options: dict[str, Any], allow_failure: bool = False) -> dict:
    argv = [binary(), command, *map(str, positional), *_flags(options), "--json"]
    done = subprocess.run(argv, capture_output=True, text=True)
    if done.returncode != 0 and not (allow_failure and done.stdout.strip()):
        raise ScizorError(done.returncode, done.stderr)
    return json.loads(done.stdout)


def info(path: str | os.PathLike, **options: Any) -> dict:
    """Episodes, steps, features, fps and sizes (``scizor-convert info``)."""
    return _run("info", [path], options)


def validate(path: str | os.PathLike, **options: Any) -> dict:
    """The doctor's findings (``scizor-convert validate``); a dataset with errors is returned,
    not raised, as the command reports it with exit 1."""
    return _run("validate", [path], options, allow_failure=True)


def convert(input: str | os.PathLike, output: str | os.PathLike, **options: Any) -> dict:
    """``scizor-convert convert`` (episode selection and feature edits as keyword arguments)."""
    return _run("convert", [input, output], options)


def score(input: str | os.PathLike, **options: Any) -> dict:
    """``scizor-convert score`` (``out="scores.parquet"`` writes the sidecar)."""
    return _run("score", [input], options)


def prune(input: str | os.PathLike, output: str | os.PathLike, **options: Any) -> dict:
    """``scizor-convert prune``: scores, thresholds, rules, chunking as keyword arguments."""
    return _run("prune", [input, output], options)


def split(input: str | os.PathLike, output: str | os.PathLike, **options: Any) -> dict:
    """``scizor-convert split`` (``val=0.1``, ``seed``, ``by_task``)."""
    return _run("split", [input, output], options)


def read_scores(path: str | os.PathLike):
    """A score sidecar (``score --out``) as a pyarrow Table: episode, frame, subop_score,
    dedup_max_sim, keep."""
    import pyarrow.parquet as pq

    return pq.read_table(path)
