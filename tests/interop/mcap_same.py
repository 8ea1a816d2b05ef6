"""Exits 0 when two MCAP recordings hold the same schemas and channels (by topic, encoding and
schema name) and the same messages (channel, log time, publish time, sequence, bytes) in the
same order, read with the mcap library; else prints the first difference and exits 1.

Usage: python mcap_same.py A.mcap B.mcap
"""
import sys

from mcap.reader import make_reader


def load(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {
            c.id: (c.topic, c.message_encoding, summary.schemas[c.schema_id].name if c.schema_id else "")
            for c in summary.channels.values()
        }
        messages = [
            (channels[m.channel_id], m.log_time, m.publish_time, m.sequence, bytes(m.data))
            for _, _, m in reader.iter_messages(log_time_order=False)
        ]
        return sorted(channels.values()), len(summary.schemas), messages


a, b = load(sys.argv[1]), load(sys.argv[2])
if a[0] != b[0] or a[1] != b[1]:
    print(f"channels or schemas differ: {len(a[0])} channels, {a[1]} schemas against {len(b[0])}, {b[1]}")
    sys.exit(1)
if a[2] != b[2]:
    first = next((i for i, (x, y) in enumerate(zip(a[2], b[2])) if x != y), min(len(a[2]), len(b[2])))
    print(f"messages differ: {len(a[2])} against {len(b[2])}, first at {first}")
    sys.exit(1)
