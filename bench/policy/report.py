#!/usr/bin/env python3
"""The policy benchmark's table and bar plot, from the per-run results that run.sh leaves.

    report.py --root bench/out/policy --doc docs/benchmarks.md [--header TEXT]

Reads ROOT/<task>/arms.json and ROOT/<task>/results/<arm>_seed<k>.json; writes ROOT/results.md,
ROOT/success.svg (also copied to docs/policy_success.svg) and replaces the section between the
markers below in the doc (appending it the first time).
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import shutil

BEGIN = "<!-- policy-benchmark:begin (bench/policy/report.py writes this section) -->"
END = "<!-- policy-benchmark:end -->"
LABELS = {"all": "(a) all data", "prune": "(b) prune, defaults", "random": "(c) random, same count",
          "oracle": "(d) oracle: defects removed", "no_discount": "(e) prune --no-discount"}
COLORS = {"all": "#888888", "prune": "#1f77b4", "random": "#bbbbbb", "oracle": "#2ca02c", "no_discount": "#9467bd"}


def collect(root: str) -> dict:
    out = {}
    for task_dir in sorted(glob.glob(os.path.join(root, "*", "arms.json"))):
        task = os.path.basename(os.path.dirname(task_dir))
        with open(task_dir) as f:
            arms = json.load(f)
        runs = {}
        for path in sorted(glob.glob(os.path.join(os.path.dirname(task_dir), "results", "*.json"))):
            with open(path) as f:
                r = json.load(f)
            arm = os.path.basename(path).rsplit("_seed", 1)[0]
            runs.setdefault(arm, []).append(r)
        out[task] = {"arms": arms, "runs": runs}
    return out


def stats(runs: list) -> tuple:
    rates = [100.0 * r["success_rate"] for r in runs]
    return sum(rates) / len(rates), min(rates), max(rates), rates


def table(data: dict) -> list[str]:
    lines = ["| task | arm | success % (mean) | seeds (min-max) | per seed | samples kept | defects removed (recall) | precision of removal | train + rollouts (s, mean per seed) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for task, d in data.items():
        for arm in LABELS:
            if arm not in d["runs"]:
                continue
            mean, lo, hi, rates = stats(d["runs"][arm])
            a = d["arms"][arm]
            secs = sum(r["train_s"] + r["eval_s"] for r in d["runs"][arm]) / len(d["runs"][arm])
            lines.append(f"| {task} | {LABELS[arm]} | {mean:.1f} | {lo:.0f}-{hi:.0f} | "
                         f"{', '.join(f'{x:.0f}' for x in rates)} | {a['samples']} | {a['recall']:.2f} | "
                         f"{a['precision']:.2f} | {secs:.0f} |")
    return lines


def removal_table(data: dict) -> list[str]:
    """Share of each label's frames that each arm removed: which defects survive curation."""
    kinds = ["pause", "back_and_forth", "retry", "slow", "none"]
    lines = ["| task | arm | " + " | ".join(f"{k} removed" if k != "none" else "steady frames removed" for k in kinds) + " |",
             "|---|---|" + "---|" * len(kinds)]
    for task, d in data.items():
        for arm in LABELS:
            shares = d["arms"].get(arm, {}).get("removed_share_by_label")
            if arm == "all" or not shares:
                continue
            lines.append(f"| {task} | {LABELS[arm]} | " + " | ".join(
                f"{shares[k]:.2f}" if k in shares else "-" for k in kinds) + " |")
    return lines


def targets(data: dict) -> list[str]:
    lines = []
    for task, d in data.items():
        r = d["runs"]
        if not all(k in r for k in ("all", "prune", "random", "oracle")):
            continue
        a, b, c, o = (stats(r[k]) for k in ("all", "prune", "random", "oracle"))
        lines.append(f"- {task}: (b) - (a) = {b[0] - a[0]:+.1f} points, seed ranges "
                     f"{'do not overlap' if b[1] > a[2] else 'overlap'} (target +20, apart): "
                     f"{'met' if b[0] - a[0] >= 20 and b[1] > a[2] else 'not met'}; "
                     f"(c) {c[0]:.1f} vs (a) {a[1]:.0f}-{a[2]:.0f} (target: within (a)'s spread): "
                     f"{'met' if a[1] <= c[0] <= a[2] else 'not met'}; "
                     f"(d) - (b) = {o[0] - b[0]:+.1f} points (target <= 10): {'met' if o[0] - b[0] <= 10 else 'not met'}")
    return lines


def svg(data: dict) -> str:
    """A grouped bar chart: one group per task, one bar per arm (mean), whiskers for the seed range."""
    arms = [a for a in LABELS if any(a in d["runs"] for d in data.values())]
    bar, gap, left, top, height = 26, 40, 50, 20, 220
    width = left + len(data) * (len(arms) * bar + gap) + 220
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height + 70}" font-family="sans-serif" font-size="12">']
    for pct in range(0, 101, 20):
        y = top + height * (1 - pct / 100)
        parts.append(f'<line x1="{left}" x2="{width - 220}" y1="{y}" y2="{y}" stroke="#ddd"/>')
        parts.append(f'<text x="{left - 6}" y="{y + 4}" text-anchor="end">{pct}</text>')
    parts.append(f'<text x="12" y="{top + height / 2}" transform="rotate(-90 12 {top + height / 2})" text-anchor="middle">success %</text>')
    x = left + gap / 2
    for task, d in data.items():
        x0 = x
        for arm in arms:
            if arm in d["runs"]:
                mean, lo, hi, _ = stats(d["runs"][arm])
                y = top + height * (1 - mean / 100)
                parts.append(f'<rect x="{x}" y="{y}" width="{bar - 4}" height="{top + height - y}" fill="{COLORS[arm]}"><title>{LABELS[arm]}: {mean:.1f}%</title></rect>')
                cx = x + (bar - 4) / 2
                parts.append(f'<line x1="{cx}" x2="{cx}" y1="{top + height * (1 - hi / 100)}" y2="{top + height * (1 - lo / 100)}" stroke="black"/>')
            x += bar
        parts.append(f'<text x="{(x0 + x) / 2}" y="{top + height + 18}" text-anchor="middle">{task}</text>')
        x += gap
    for i, arm in enumerate(arms):
        y = top + 10 + 20 * i
        parts.append(f'<rect x="{width - 210}" y="{y - 10}" width="12" height="12" fill="{COLORS[arm]}"/>')
        parts.append(f'<text x="{width - 192}" y="{y}">{LABELS[arm]}</text>')
    parts.append(f'<text x="{left}" y="{top + height + 40}">bars: mean over seeds; whiskers: min-max</text>')
    parts.append("</svg>")
    return "\n".join(parts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", required=True)
    ap.add_argument("--doc")
    ap.add_argument("--header", default="")
    args = ap.parse_args(argv)
    data = collect(args.root)
    if not data:
        raise SystemExit(f"no results under {args.root}")
    with open(os.path.join(args.root, "success.svg"), "w") as f:
        f.write(svg(data))
    body = [args.header, ""] if args.header else []
    body += table(data) + [""] + removal_table(data) + [""] + targets(data)
    with open(os.path.join(args.root, "results.md"), "w") as f:
        f.write("\n".join(body) + "\n")
    print("\n".join(body))
    if args.doc:
        shutil.copyfile(os.path.join(args.root, "success.svg"), os.path.join(os.path.dirname(args.doc), "policy_success.svg"))
        section = [BEGIN, *body, "", "![success per arm](policy_success.svg)", END]
        with open(args.doc) as f:
            text = f.read()
        if BEGIN in text and END in text:
            head, rest = text.split(BEGIN, 1)
            text = head + "\n".join(section) + rest.split(END, 1)[1]
        else:
            text = text.rstrip("\n") + "\n\n## Policy benchmark: does curation help a trained policy?\n\n" + "\n".join(section) + "\n"
        with open(args.doc, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
