#!/usr/bin/env python3
"""The training sets of the benchmark's arms, each made by `scizor-convert prune` from one demo file.

    arms.py --data lift.hdf5 --labels lift_labels.json --bin target/release/scizor-convert --out DIR

  all         the demos as recorded
  prune       `prune IN OUT` with default settings: scores computed by us (the built-in progress
              model trained on the file, built-in chunk embeddings), robomimic preset
  random      the control: as many transitions as `prune` removed, chosen uniformly at random
              (seeded), removed through the same prune (a `keep` sidecar), so chunking is the same
  oracle      exactly the injected defect frames removed (a `keep` sidecar from the labels)
  no_discount `prune IN OUT --no-discount`, scored with the model `prune` trained (same seed and
              data, so the same model; saved once instead of trained twice)

Writes DIR/<arm>.hdf5 and DIR/arms.json: per arm the samples kept, the episodes written, the
transitions removed and how many of them were defects (recall and precision against the labels).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

ARMS = ("all", "prune", "random", "oracle", "no_discount")


def prune(binary: str, data: str, out: str, plan: str, *extra: str) -> dict:
    cmd = [binary, "prune", data, out, "--json", "--quiet", "--force", "--plan-out", plan, *extra]
    t0 = time.time()
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
    summary = json.loads(done.stdout)
    summary["wall_s"] = round(time.time() - t0, 1)
    return summary


def kept_samples(plan_path: str, lengths: dict) -> dict:
    """{episode: bool array} of the source frames written as samples (sample_mask 1)."""
    with open(plan_path) as f:
        plan = json.load(f)
    kept = {ep: np.zeros(n, dtype=bool) for ep, n in lengths.items()}
    for seg in plan["segments"]:
        mask = np.asarray(seg["sample_mask"], dtype=bool)
        kept[seg["source"]][seg["start"]:seg["end"]] |= mask
    return kept


def keep_sidecar(path: str, keep: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    eps, frames, flags = [], [], []
    for ep, mask in keep.items():
        eps += [ep] * len(mask)
        frames.append(np.arange(len(mask), dtype=np.int64))
        flags.append(mask)
    pq.write_table(pa.table({"episode": pa.array(eps, pa.string()),
                             "frame": pa.array(np.concatenate(frames), pa.int64()),
                             "keep": pa.array(np.concatenate(flags), pa.bool_())}), path)


def removal_quality(kept: dict, labels: dict) -> dict:
    """What a removal hit: recall and precision against the defect labels, and per label the
    share of its frames removed (`none`: steady frames removed, the cost)."""
    removed = np.concatenate([~kept[ep] for ep in kept])
    label = np.concatenate([np.asarray(labels[ep]) for ep in kept])
    bad = label != "none"
    n_removed = int(removed.sum())
    hits = int((removed & bad).sum())
    by_label = {kind: round(float(removed[label == kind].mean()), 4)
                for kind in sorted(set(label.tolist())) if (label == kind).any()}
    return {"removed": n_removed, "removed_defects": hits,
            "recall": hits / max(int(bad.sum()), 1), "precision": hits / max(n_removed, 1),
            "removed_share_by_label": by_label}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--labels", required=True)
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--prune-args", default="", help="extra options for the arm that trains the model (tests: --train-steps 50)")
    ap.add_argument("--quality-only", action="store_true",
                    help="recompute the removal figures of arms.json from the plans already in --out")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    with open(args.labels) as f:
        labels = json.load(f)["demos"]
    per_frame = {ep: d["labels"] for ep, d in labels.items()}
    defect = {ep: np.array([lab != "none" for lab in d]) for ep, d in per_frame.items()}
    lengths = {ep: len(m) for ep, m in defect.items()}
    if args.quality_only:
        with open(os.path.join(args.out, "arms.json")) as f:
            report = json.load(f)
        for arm in report:
            kept = (kept_samples(os.path.join(args.out, f"{arm}_plan.json"), lengths) if arm != "all"
                    else {ep: np.ones(n, dtype=bool) for ep, n in lengths.items()})
            report[arm].update(removal_quality(kept, per_frame))
        with open(os.path.join(args.out, "arms.json"), "w") as f:
            json.dump(report, f, indent=1)
        return
    extra = args.prune_args.split()
    wanted = args.arms.split(",")
    report = {}
    path = lambda arm: os.path.join(args.out, f"{arm}.hdf5")  # noqa: E731
    plan = lambda arm: os.path.join(args.out, f"{arm}_plan.json")  # noqa: E731

    def arm_report(arm: str, summary: dict, **extra) -> dict:
        kept = kept_samples(plan(arm), lengths)
        return {"samples": summary["transitions_kept"], "episodes": summary["episodes_out"], **extra,
                **removal_quality(kept, per_frame)}

    shutil.copyfile(args.data, path("all"))
    everything = {ep: np.ones(n, dtype=bool) for ep, n in lengths.items()}
    report["all"] = {"samples": sum(lengths.values()), "episodes": len(lengths), **removal_quality(everything, per_frame)}

    model = os.path.join(args.out, "model")
    summary = prune(args.bin, args.data, path("prune"), plan("prune"), "--save-model", model, *extra)
    report["prune"] = arm_report("prune", summary, scores=summary["scores"], seconds=summary["wall_s"])
    n_removed = summary["transitions_in"] - summary["transitions_kept"]

    if "random" in wanted:
        rng = np.random.default_rng(args.seed)
        order = list(lengths)
        flat = np.ones(sum(lengths.values()), dtype=bool)
        flat[rng.choice(len(flat), n_removed, replace=False)] = False
        keep, at = {}, 0
        for ep in order:
            keep[ep] = flat[at:at + lengths[ep]]
            at += lengths[ep]
        sidecar = os.path.join(args.out, "random_keep.parquet")
        keep_sidecar(sidecar, keep)
        s = prune(args.bin, args.data, path("random"), plan("random"), "--scores", sidecar)
        report["random"] = arm_report("random", s)

    if "oracle" in wanted:
        sidecar = os.path.join(args.out, "oracle_keep.parquet")
        keep_sidecar(sidecar, {ep: ~m for ep, m in defect.items()})
        s = prune(args.bin, args.data, path("oracle"), plan("oracle"), "--scores", sidecar)
        report["oracle"] = arm_report("oracle", s)

    if "no_discount" in wanted:
        s = prune(args.bin, args.data, path("no_discount"), plan("no_discount"), "--model", model, "--no-discount")
        report["no_discount"] = arm_report("no_discount", s, scores=s["scores"], seconds=s["wall_s"])
    with open(os.path.join(args.out, "arms.json"), "w") as f:
        json.dump(report, f, indent=1)
    json.dump(report, sys.stdout)
    print()


if __name__ == "__main__":
    main()
