"""Builds the MCAP read-and-decode benchmark input: a ROS 2 recording of about 300 MB made from a
real rosbag2 fixture by repeating its messages COPIES times, each copy shifted forward in time so
log and publish times keep increasing, written with the python mcap Writer in zstd chunks.

Schemas, channels (topics, encodings, metadata) and the file's metadata records are kept as they
are. A channel mcap_ros2 cannot decode (not cdr + ros2msg, or a schema its parser refuses) is left
out, so both contenders decode every message in the file.

    python bench/make_mcap_bench_data.py SRC.mcap OUT.mcap [--copies 230]
"""

import argparse
import os
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("out")
    ap.add_argument("--copies", type=int, default=230, help="times the source messages are repeated (230: ~300 MB)")
    ap.add_argument("--chunk-size", type=int, default=1024 * 1024, help="uncompressed chunk size target, bytes")
    args = ap.parse_args()

    with open(args.src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            sys.exit(f"{args.src}: no summary section")
        schemas = summary.schemas
        channels = summary.channels
        messages = [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data) for _, _, m in reader.iter_messages(log_time_order=True)]
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]

    # Which channels mcap_ros2 decodes: try its decoder on one message of each.
    factory = DecoderFactory()
    skip = set()
    first = {}
    for cid, _, _, _, data in messages:
        first.setdefault(cid, data)
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        reason = None
        if ch.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            reason = f"encoding {ch.message_encoding}/{schema.encoding if schema else 'no schema'}"
        else:
            try:
                dec = factory.decoder_for(ch.message_encoding, schema)
                if dec is None:
                    reason = "no mcap_ros2 decoder"
                elif cid in first:
                    dec(first[cid])
            except Exception as e:  # noqa: BLE001 - any refusal means the channel is left out
                reason = f"mcap_ros2: {e}"
        if reason:
            skip.add(cid)
            print(f"skipping channel {cid} {ch.topic}: {reason}", file=sys.stderr)

    messages = [m for m in messages if m[0] not in skip]
    if not messages:
        sys.exit("no decodable messages")
    start = min(m[2] for m in messages)
    end = max(m[2] for m in messages)
    # One copy spans [start, end]; the next begins a median gap later.
    times = sorted(m[2] for m in messages)
    gaps = sorted(b - a for a, b in zip(times, times[1:]) if b > a)
    period = end - start + (gaps[len(gaps) // 2] if gaps else 1_000_000)

    tmp = args.out + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    count = 0
    with open(tmp, "wb") as out:
        w = Writer(out, chunk_size=args.chunk_size, compression=CompressionType.ZSTD)
        w.start(profile=summary_profile(args.src), library="scizor bench/make_mcap_bench_data.py")
        schema_ids = {}
        new_ids = {}
        for cid in sorted(channels):
            if cid in skip:
                continue
            ch = channels[cid]
            sid = 0
            if ch.schema_id:
                if ch.schema_id not in schema_ids:
                    s = schemas[ch.schema_id]
                    schema_ids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                sid = schema_ids[ch.schema_id]
            # The writer numbers channels itself; keep a map from the source id.
            new_ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
        seq = {}
        for copy in range(args.copies):
            shift = copy * period
            for cid, _, log_time, publish_time, data in messages:
                new_id = new_ids[cid]
                s = seq.get(new_id, 0)
                seq[new_id] = s + 1
                w.add_message(new_id, log_time + shift, data, publish_time + shift, sequence=s)
                count += 1
        for name, md in metadata:
            w.add_metadata(name, md)
        w.finish()
    os.replace(tmp, args.out)
    size = os.path.getsize(args.out)
    print(f"{args.out}: {size / 1e6:.1f} MB, {count} messages on {len(new_ids)} channels ({args.copies} copies of {len(messages)})")


def summary_profile(path):
    with open(path, "rb") as f:
        return make_reader(f).get_header().profile


if __name__ == "__main__":
    main()
