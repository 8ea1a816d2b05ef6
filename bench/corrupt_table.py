"""Markdown table of corruption-campaign tallies (bench/out/corrupt-N-SEED.jsonl, as
tests/corruption.rs writes them with SCIZOR_CORRUPT_REPORT): one row per format and command.

Usage: python3 bench/corrupt_table.py bench/out/corrupt-300-1.jsonl [...]
"""
import json
import sys

print("| seed | format | command | runs | exit 0 | exit 1 | native crashes contained | crashes | panics | hangs | unnamed errors | outputs left | inputs changed |")
print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for path in sys.argv[1:]:
    for line in open(path):
        row = json.loads(line)
        if row["seed"] == "regressions":
            continue  # the fixed cases of tests/corruption.rs, run beside the campaign
        for command, t in row["commands"].items():
            print(f"| {row['seed']} | {row['format']} | {command} | {t['runs']} | {t['exit_0']} | {t['exit_1']} | "
                  f"{t.get('native_crashes_contained', 0)} | {t['crashes']} | {t['panics']} | {t['hangs']} | "
                  f"{t['unnamed_errors']} | {t['outputs_left']} | {t['inputs_changed']} |")
