"""What the Ray and Slurm launchers share: the steps of a sharded run as scizor-convert
command lines, and which of the user's options each command takes.

A sharded run is map then reduce (docs/scale.md):

- convert: `convert IN part-K --shard K/N` for every K, then `merge part-0 ... --out OUT`;
- score:   `score IN --train-only --save-model MODEL` (unless --model or --probs is given),
           `score IN --model MODEL --shard K/N --out partial-K.parquet` for every K,
           `score IN --model MODEL --reduce partials/ --out OUT`;
- prune:   the score steps into scores.parquet (unless --scores is given), then
           `prune IN part-K --scores scores.parquet --shard K/N` for every K and the merge.

Every step writes its output under a temporary name and renames it at the end (the CLI does
that), so a retried step is idempotent and a finished step can be skipped (--resume).
"""

import os
import re
import subprocess
import time
from dataclasses import dataclass, field


@dataclass
class Step:
    """One command of a run; `shards` is None for a single task, else the count of map tasks,
    each getting `--shard K/N` and its own output (`output` with {k} filled in)."""

    name: str
    args: list
    output: str
    shards: int = None

    def command(self, binary, k=None):
        return [binary] + [self.fill(a, k) for a in self.args]

    def output_of(self, k=None):
        return self.fill(self.output, k)

    def fill(self, text, k):
        """{k}, {k:05d} and {n} in a shard's arguments; anything else is left as it is."""
        if k is None:
            return text
        return re.sub(r"\{k(:05d)?\}", lambda m: f"{k:05d}" if m.group(1) else str(k), text).replace("{n}", str(self.shards))


@dataclass
class Plan:
    steps: list = field(default_factory=list)


def flags_of(binary, command):
    """Every long option `scizor-convert COMMAND` takes, and whether it takes a value, read
    from its --help (so a user's option goes to each step that understands it)."""
    text = subprocess.run([binary, command, "--help"], check=True, capture_output=True, text=True).stdout
    flags = {}
    for match in re.finditer(r"^\s+(?:-\w, )?--([a-z0-9-]+)(?: <[^>]+>(?:\.\.\.)?)?", text, re.M):
        flag = match.group(1)
        flags[flag] = "<" in match.group(0)
    return flags


def split_options(options, accepted):
    """The options (a flat list) `accepted` (flag -> takes a value) takes."""
    out, i = [], 0
    while i < len(options):
        arg = options[i]
        name = arg[2:].split("=", 1)[0] if arg.startswith("--") else None
        takes_value = accepted.get(name)
        has_inline = "=" in arg
        span = 1 if (takes_value is None or not takes_value or has_inline) else 2
        if name in accepted:
            out.extend(options[i : i + span])
        i += span
    return out


def option_value(options, flag):
    for i, arg in enumerate(options):
        if arg == flag and i + 1 < len(options):
            return options[i + 1]
        if arg.startswith(flag + "="):
            return arg.split("=", 1)[1]
    return None


def without(options, flags_with_value, flags_alone=()):
    out, i = [], 0
    while i < len(options):
        arg = options[i]
        if arg in flags_with_value:
            i += 2
            continue
        if arg.split("=", 1)[0] in flags_with_value or arg in flags_alone:
            i += 1
            continue
        out.append(arg)
        i += 1
    return out


def plan(binary, command, source, target, shards, work, options, train_episodes=None):
    """The steps of a sharded `command` of `source` into `target`, with intermediate results
    under `work`."""
    p = Plan()
    parts = os.path.join(work, "parts")
    if command == "convert":
        accepted = flags_of(binary, "convert")
        opts = split_options(options, accepted)
        part = os.path.join(parts, "part-{k:05d}")
        p.steps.append(Step("convert", ["convert", source, part, "--shard", "{k}/{n}", "--force", "--json", "-q"] + opts, part, shards))
        p.steps.append(merge_step(binary, part, shards, target, options))
        return p
    score_flags = flags_of(binary, "score")
    scores = target if command == "score" else os.path.join(work, "scores.parquet")
    given_scores = option_value(options, "--scores") if command == "prune" else None
    if not given_scores:
        score_opts = split_options(without(options, {"--scores", "--out", "--save-model"}, {"--train"}), score_flags)
        model = option_value(options, "--model")
        if model is None and option_value(options, "--probs") is None:
            model = os.path.join(work, "model")
            train = ["score", source, "--train-only", "--save-model", model, "--force", "--json", "-q"] + score_opts
            if train_episodes:
                train += ["--train-episodes", str(train_episodes)]
            p.steps.append(Step("train", train, model))
            score_opts = score_opts + ["--model", model]
        partial = os.path.join(work, "partials", "partial-{k:05d}.parquet")
        p.steps.append(
            Step("score", ["score", source, "--out", partial, "--shard", "{k}/{n}", "--force", "--json", "-q"] + score_opts, partial, shards)
        )
        p.steps.append(
            Step("reduce", ["score", source, "--reduce", os.path.join(work, "partials"), "--out", scores, "--force", "--json", "-q"] + score_opts, scores)
        )
    else:
        scores = given_scores
    if command == "score":
        return p
    prune_flags = flags_of(binary, "prune")
    prune_opts = split_options(without(options, {"--scores", "--model", "--probs", "--embeddings", "--save-model"}, {"--train", "--builtin-embeddings"}), prune_flags)
    part = os.path.join(parts, "part-{k:05d}")
    p.steps.append(
        Step("prune", ["prune", source, part, "--scores", scores, "--shard", "{k}/{n}", "--force", "--json", "-q"] + prune_opts, part, shards)
    )
    p.steps.append(merge_step(binary, part, shards, target, options))
    return p


def merge_step(binary, part, shards, target, options):
    merge_flags = flags_of(binary, "merge")
    opts = split_options(without(options, {"--out"}), {k: v for k, v in merge_flags.items() if k in ("force", "from")})
    inputs = [part.format(k=k) for k in range(shards)]
    return Step("merge", ["merge"] + inputs + ["--out", target, "--json", "-q"] + opts, target)


def ran_and_skipped(result):
    items = result if isinstance(result, list) else [result]
    skipped = sum(1 for r in items if isinstance(r, dict) and r.get("skipped"))
    return {"ran": len(items) - skipped, "skipped": skipped}


def summary(results, started, retries, target):
    """One summary of a run from the steps' --json outputs."""
    final = results.get("merge") or results.get("reduce") or {}
    final = final if isinstance(final, dict) else {}
    out = {
        "output": target,
        "elapsed_s": round(time.time() - started, 3),
        "retries": retries,
        # Per step: tasks run, and tasks skipped because their output existed (--resume).
        "steps": {name: ran_and_skipped(r) for name, r in results.items()},
    }
    for key in ("episodes_out", "steps", "bytes_out", "rows", "kept"):
        if key in final:
            out["steps_total" if key == "steps" else key] = final[key]
    shards = results.get("prune") or results.get("convert") or []
    if isinstance(shards, list) and shards:
        out["episodes_in"] = sum(r.get("episodes_in", 0) for r in shards)
        if shards and all("transitions_kept" in r for r in shards):
            out["transitions_in"] = sum(r["transitions_in"] for r in shards)
            out["transitions_kept"] = sum(r["transitions_kept"] for r in shards)
    return out
