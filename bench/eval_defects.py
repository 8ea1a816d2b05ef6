#!/usr/bin/env python3
"""Score a curation run against the injected defects of bench/generate_defects.py.

Usage:
  eval_defects.py LABELS.parquet SCORES.parquet [--keep-column keep] [--threshold-sweep]
                  [--alpha 0.5] [--fractions 0.1,0.2,0.3,0.4,0.5] [--tolerance T] [--markdown-row NAME]

LABELS is the table generate_defects.py writes (episode, frame, label); SCORES is the sidecar
`scizor-convert score --out` writes (episode, frame, subop_score, ..., keep), or any table with
episode, frame and a boolean keep column (false = removed) and/or a subop_score column.

What is measured (on the frames of LABELS; a removed frame is one with keep == false):
  per label       frames, removed, recall = removed / frames.  For `none` that number is the
                  share of clean frames thrown away (the false-removal rate), not a recall.
  defect_recall   removed defect frames / defect frames (all labels but none)
  precision       removed frames whose label != none / removed frames (null when nothing is removed)
  precision_within_T  (with --tolerance T > 0) a removed clean frame within T frames of a defect
                  frame of the same episode counts as a hit: SCIZOR's score of a frame averages the
                  2 s windows that start before it and its backward discount raises the frames just
                  before a stall, so removals next to a defect are expected by construction.
`keep` includes every removal reason (suboptimal, duplicate, keep mask): a score table does not say
which rule removed a frame, so these are the numbers of the whole curation.  For suboptimality
alone use --threshold-sweep, which re-decides from subop_score.

Ranking (with a subop_score column): the mixed score m below ranks every labelled frame, defect
frames being the positives. average_precision is the mean, over the defect frames, of the
precision of the ranking down to each; r_precision is the precision of the top R frames, R the
number of defect frames. A perfect ranking has 1 for both and chance has the defect share, which
`ranking` reports beside them. precision_ceiling is what any scorer can reach at the removed
fraction, min(1, defect share / removed fraction), and precision_of_ceiling their ratio.

--threshold-sweep: from subop_score, m = alpha * mean_episode(S) + (1 - alpha) * S (alpha 0.5, the
mean over every scored frame of the episode, as `prune` mixes), and for each removal fraction F
thr = np.percentile(all m, 100 * (1 - F)) (linear interpolation), remove m > thr: the
`--subop-remove F` rule of scizor-convert.  Reports per-label recall and precision per F, plus the
area under the ROC curve of m (and of the unmixed S) for every defect label against `none`, a
threshold-free measure of how well the score ranks defects above clean frames.

Frames of LABELS missing from SCORES count as kept (prune keeps episodes without rows) and are
reported; SCORES rows without a label are ignored except that they take part in the episode means
and the percentile, as they would in prune.  Output: a table on stderr, JSON on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

LABEL_ORDER = ("none", "pause", "back_and_forth", "retry", "slow")


def read_table(path: str, columns=None) -> dict:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    out = {}
    for name in table.column_names if columns is None else columns:
        if name in table.column_names:
            out[name] = table.column(name).combine_chunks()
    return out


def keys_of(episodes, frames, codes: dict) -> np.ndarray:
    """int64 keys (episode code << 32 | frame), codes extended with unseen episode names."""
    ep = np.array([codes.setdefault(e, len(codes)) for e in episodes], dtype=np.int64)
    fr = np.asarray(frames, dtype=np.int64)
    if fr.size and (fr.min() < 0 or fr.max() >= 1 << 32):
        raise SystemExit("frame numbers out of range")
    return (ep << 32) | fr


def match(label_keys: np.ndarray, score_keys: np.ndarray) -> np.ndarray:
    """For every label row the index of its score row, -1 where there is none."""
    order = np.argsort(score_keys, kind="stable")
    sk = score_keys[order]
    if sk.size and (np.diff(sk) == 0).any():
        raise SystemExit("SCORES has duplicate (episode, frame) rows")
    pos = np.searchsorted(sk, label_keys)
    pos_c = np.minimum(pos, max(len(sk) - 1, 0))
    hit = (pos < len(sk)) & (sk[pos_c] == label_keys) if sk.size else np.zeros(len(label_keys), bool)
    return np.where(hit, order[pos_c] if sk.size else -1, -1)


def auroc(pos: np.ndarray, neg: np.ndarray):
    """Mann-Whitney AUC (ties count half); None when a side is empty."""
    if len(pos) == 0 or len(neg) == 0:
        return None
    allv = np.concatenate([pos, neg])
    order = np.argsort(allv, kind="mergesort")
    ranks = np.empty(len(allv))
    sv = allv[order]
    i = 0
    while i < len(sv):  # average ranks over ties
        j = i
        while j + 1 < len(sv) and sv[j + 1] == sv[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    r_pos = ranks[: len(pos)].sum()
    return float((r_pos - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def near_defect(episode_codes: np.ndarray, frames: np.ndarray, defect: np.ndarray, tol: int) -> np.ndarray:
    """Frames within tol frames of a defect frame of the same episode (defect frames included)."""
    near = defect.copy()
    if tol <= 0:
        return near
    for code in np.unique(episode_codes[defect]):
        rows = np.flatnonzero(episode_codes == code)
        f = frames[rows]
        bad = np.sort(f[defect[rows]])
        i = np.searchsorted(bad, f)
        dist = np.minimum(np.abs(f - bad[np.clip(i - 1, 0, len(bad) - 1)]), np.abs(bad[np.clip(i, 0, len(bad) - 1)] - f))
        near[rows] = dist <= tol
    return near


def mixed_score(s: np.ndarray, s_codes: np.ndarray, n_codes: int, alpha: float) -> np.ndarray:
    """alpha * episode mean + (1 - alpha) * S, as prune mixes."""
    sums = np.bincount(s_codes, weights=s, minlength=n_codes)
    counts = np.bincount(s_codes, minlength=n_codes)
    return alpha * (sums / np.maximum(counts, 1))[s_codes] + (1 - alpha) * s


def ranking_quality(score: np.ndarray, positive: np.ndarray) -> dict:
    """Average precision and R-precision of ranking by `score`, highest first (ties in the
    order given), with what a perfect ranking (1) and chance (the positive share) give."""
    n_pos = int(positive.sum())
    if n_pos == 0 or len(score) == 0:
        return {"average_precision": None, "r_precision": None, "perfect": 1.0, "chance": None}
    order = np.argsort(-score, kind="stable")
    hits = positive[order]
    cum = np.cumsum(hits)
    ranks = np.flatnonzero(hits) + 1
    ap = float((cum[hits] / ranks).mean())
    return {"average_precision": ap, "r_precision": float(cum[n_pos - 1] / n_pos), "perfect": 1.0,
            "chance": n_pos / len(score)}


def summarize(labels: np.ndarray, removed: np.ndarray, near: np.ndarray | None, tol: int) -> dict:
    present = [l for l in LABEL_ORDER if (labels == l).any()] + sorted(set(labels) - set(LABEL_ORDER))
    by_label = {}
    for lab in present:
        sel = labels == lab
        n, r = int(sel.sum()), int((removed & sel).sum())
        by_label[lab] = {"frames": n, "removed": r, "recall": r / n if n else None}
    defect = labels != "none"
    n_rem = int(removed.sum())
    out = {
        "frames": int(len(labels)),
        "removed": n_rem,
        "removed_fraction": n_rem / len(labels) if len(labels) else None,
        "by_label": by_label,
        "defect_recall": float((removed & defect).sum() / defect.sum()) if defect.any() else None,
        "precision": float((removed & defect).sum() / n_rem) if n_rem else None,
    }
    if near is not None and tol > 0:
        out[f"precision_within_{tol}"] = float((removed & near).sum() / n_rem) if n_rem else None
    share = float(defect.mean()) if len(labels) else None
    ceiling = min(1.0, share / out["removed_fraction"]) if share is not None and n_rem else None
    out["precision_ceiling"] = ceiling
    out["precision_of_ceiling"] = out["precision"] / ceiling if ceiling else None
    return out


def fmt(v) -> str:
    return "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))


def print_table(title: str, summary: dict, tol: int, out=sys.stderr) -> None:
    print(title, file=out)
    print(f"  {'label':26s} {'frames':>7s} {'removed':>8s} {'recall':>7s}", file=out)
    for lab, row in summary["by_label"].items():
        name = lab + (" (false-removal rate)" if lab == "none" else "")
        print(f"  {name:26s} {row['frames']:7d} {row['removed']:8d} {fmt(row['recall']):>7s}", file=out)
    extra = f", precision within {tol} frames {fmt(summary.get(f'precision_within_{tol}'))}" if tol > 0 else ""
    print(f"  removed {summary['removed']} of {summary['frames']} ({fmt(summary['removed_fraction'])}), defect recall "
          f"{fmt(summary['defect_recall'])}, precision {fmt(summary['precision'])}{extra}", file=out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("labels", help="labels Parquet from generate_defects.py")
    p.add_argument("scores", help="score sidecar Parquet (scizor-convert score --out)")
    p.add_argument("--keep-column", default="keep", help="boolean column, false = removed (default keep)")
    p.add_argument("--threshold-sweep", action="store_true", help="re-decide from subop_score at several fractions")
    p.add_argument("--alpha", type=float, default=0.5, help="weight of the episode mean in the mix (0.5)")
    p.add_argument("--fractions", default="0.1,0.2,0.3,0.4,0.5", help="removal fractions of the sweep")
    p.add_argument("--tolerance", type=int, default=0,
                   help="also report precision counting removals within T frames of a defect as hits")
    p.add_argument("--markdown-row", metavar="NAME",
                   help="print one Markdown table row of the keep column instead of the JSON: NAME, defect "
                        "share, recall of pause / back_and_forth / retry / slow / all defects, precision, "
                        "precision within T (with --tolerance), removed fraction")
    args = p.parse_args(argv)

    lab = read_table(args.labels, ["episode", "frame", "label"])
    for col in ("episode", "frame", "label"):
        if col not in lab:
            raise SystemExit(f"{args.labels}: no column {col!r}")
    sc = read_table(args.scores)
    for col in ("episode", "frame"):
        if col not in sc:
            raise SystemExit(f"{args.scores}: no column {col!r}")
    have_keep = args.keep_column in sc
    if args.markdown_row is not None and not have_keep:
        raise SystemExit(f"{args.scores}: --markdown-row needs the {args.keep_column!r} column")
    if not have_keep and not args.threshold_sweep:
        raise SystemExit(f"{args.scores}: no column {args.keep_column!r} (and no --threshold-sweep)")
    if args.threshold_sweep and "subop_score" not in sc:
        raise SystemExit(f"{args.scores}: --threshold-sweep needs a subop_score column")

    codes: dict = {}
    l_ep = lab["episode"].to_pylist()
    l_keys = keys_of(l_ep, lab["frame"].to_numpy(zero_copy_only=False), codes)
    s_keys = keys_of(sc["episode"].to_pylist(), sc["frame"].to_numpy(zero_copy_only=False), codes)
    if (np.diff(np.sort(l_keys)) == 0).any():
        raise SystemExit("LABELS has duplicate (episode, frame) rows")
    idx = match(l_keys, s_keys)
    missing = int((idx < 0).sum())
    labels = np.array(lab["label"].to_pylist(), dtype=object)
    l_codes = l_keys >> 32
    l_frames = l_keys & 0xFFFFFFFF
    defect = labels != "none"
    near = near_defect(l_codes, l_frames, defect, args.tolerance) if args.tolerance > 0 else None
    result = {"labels": args.labels, "scores": args.scores, "frames_without_score": missing,
              "score_rows_without_label": int(len(s_keys) - (idx >= 0).sum())}
    if missing:
        print(f"warning: {missing} labelled frames have no score row; counted as kept", file=sys.stderr)

    if have_keep:
        keep_col = sc[args.keep_column]
        if keep_col.null_count:
            raise SystemExit(f"{args.scores}: {keep_col.null_count} null values in {args.keep_column!r}")
        keep = np.asarray(keep_col.to_numpy(zero_copy_only=False), dtype=bool)
        removed = np.zeros(len(labels), bool)
        removed[idx >= 0] = ~keep[idx[idx >= 0]]
        result["keep"] = summarize(labels, removed, near, args.tolerance)
        print_table(f"keep column {args.keep_column!r} (every removal reason)", result["keep"], args.tolerance)

    if "subop_score" in sc:
        s = np.asarray(sc["subop_score"].to_numpy(zero_copy_only=False), dtype=np.float64)
        if not np.isfinite(s).all():
            raise SystemExit(f"{args.scores}: non-finite subop_score values")
        m = mixed_score(s, s_keys >> 32, len(codes), args.alpha)
        have = idx >= 0
        m_lab = np.full(len(labels), -np.inf)
        m_lab[have] = m[idx[have]]
        result["ranking"] = {"alpha": args.alpha, **ranking_quality(m_lab, defect)}
        r = result["ranking"]
        print(f"  ranking by the mixed score (alpha {args.alpha}): average precision {fmt(r['average_precision'])}, "
              f"R-precision {fmt(r['r_precision'])} (perfect 1, chance {fmt(r['chance'])})", file=sys.stderr)

    if args.threshold_sweep:  # s, m, have and m_lab from the ranking above
        s_lab = np.full(len(labels), -np.inf)
        s_lab[have] = s[idx[have]]
        auc = {}
        for l in [x for x in LABEL_ORDER[1:] if (labels == x).any()]:
            pos, neg = (labels == l) & have, (labels == "none") & have
            auc[l] = {"mixed": auroc(m_lab[pos], m_lab[neg]), "unmixed": auroc(s_lab[pos], s_lab[neg])}
        pos, neg = defect & have, (~defect) & have
        auc["all_defects"] = {"mixed": auroc(m_lab[pos], m_lab[neg]), "unmixed": auroc(s_lab[pos], s_lab[neg])}
        sweep = []
        for frac in [float(x) for x in args.fractions.split(",") if x]:
            thr = float(np.percentile(m, 100 * (1 - frac)))
            removed = have & (m_lab > thr)
            row = {"remove_fraction": frac, "threshold": thr, **summarize(labels, removed, near, args.tolerance)}
            sweep.append(row)
        result["sweep"] = {"alpha": args.alpha, "auroc": auc, "rows": sweep}
        present = [l for l in LABEL_ORDER if (labels == l).any()]
        print(f"subop_score sweep (alpha {args.alpha}; remove m > percentile(m, 100 (1 - F)))", file=sys.stderr)
        head = f"  {'F':>5s} {'thr':>7s} " + " ".join(f"{l[:14]:>14s}" for l in present) + \
            f" {'defect rec':>10s} {'precision':>9s}" + (f" {'prec@' + str(args.tolerance):>9s}" if near is not None else "")
        print(head, file=sys.stderr)
        for row in sweep:
            cells = " ".join(f"{fmt(row['by_label'][l]['recall']):>14s}" for l in present)
            tail = f" {fmt(row.get(f'precision_within_{args.tolerance}')):>9s}" if near is not None else ""
            print(f"  {row['remove_fraction']:5.2f} {row['threshold']:7.4f} {cells} {fmt(row['defect_recall']):>10s} "
                  f"{fmt(row['precision']):>9s}{tail}", file=sys.stderr)
        print("  (the none column is the share of clean frames removed)", file=sys.stderr)
        print("  AUROC vs none (mixed / unmixed): " + ", ".join(
            f"{k} {fmt(v['mixed'])}/{fmt(v['unmixed'])}" for k, v in auc.items()), file=sys.stderr)
    if args.markdown_row is not None:
        print(markdown_row(args.markdown_row, labels, result["keep"], args.tolerance, result.get("ranking")))
    else:
        print(json.dumps(result, indent=1))
    return 0


def markdown_row(name: str, labels: np.ndarray, summary: dict, tol: int, ranking: dict | None = None) -> str:
    """The row bench/run_defect_bench.sh and run_defect_ceiling.sh tabulate; a label the data
    lacks is "-". With `ranking`, four more cells: the precision ceiling, precision as a share
    of it, average precision and R-precision."""
    def cell(v):
        return "-" if v is None else f"{v:.2f}"

    share = float((labels != "none").mean()) if len(labels) else None
    recalls = [summary["by_label"].get(l, {}).get("recall") for l in LABEL_ORDER[1:]]
    cells = [name, cell(share), *map(cell, recalls), cell(summary["defect_recall"]), cell(summary["precision"])]
    if tol > 0:
        cells.append(cell(summary.get(f"precision_within_{tol}")))
    cells.append("-" if summary["removed_fraction"] is None else f"{summary['removed_fraction']:.3f}")
    if ranking is not None:
        cells += [cell(summary["precision_ceiling"]), cell(summary["precision_of_ceiling"]),
                  cell(ranking["average_precision"]), cell(ranking["r_precision"])]
    return "| " + " | ".join(cells) + " |"


if __name__ == "__main__":
    sys.exit(main())
