#!/usr/bin/env python3
"""Independent checks of MCAP files scizor-convert writes, with the python `mcap` library
(foxglove's reader) and `mcap_ros2` (its ROS 2 CDR decoder).

  compare IN.mcap OUT.mcap
      OUT holds exactly IN's content: the same schemas (id, name, encoding, data) and channels
      (id, topic, message encoding, schema id, metadata), those without messages included;
      the same messages in the same order (channel, sequence, log time, publish time, bytes);
      the same metadata records and attachments; the same header profile. Prints one JSON line.
  decode FILE.mcap
      Every message on a `cdr` channel with a `ros2msg` schema decodes with mcap_ros2.

Exit 1 with one problem per line on stderr when a check fails.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def content(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        schemas = {s.id: (s.name, s.encoding, bytes(s.data)) for s in summary.schemas.values()}
        channels = {
            c.id: (c.topic, c.message_encoding, c.schema_id, dict(c.metadata)) for c in summary.channels.values()
        }
        messages = [
            (m.channel_id, m.sequence, m.log_time, m.publish_time, bytes(m.data))
            for _, _, m in reader.iter_messages(log_time_order=False)
        ]
        metadata = sorted((m.name, tuple(sorted(m.metadata.items()))) for m in reader.iter_metadata())
        attachments = sorted(
            (a.name, a.media_type, a.log_time, a.create_time, bytes(a.data)) for a in reader.iter_attachments()
        )
    return {"profile": header.profile, "schemas": schemas, "channels": channels, "messages": messages,
            "metadata": metadata, "attachments": attachments}


def cmd_compare(a_path, b_path):
    a, b = content(a_path), content(b_path)
    problems = [f"{key} differ" for key in a if a[key] != b[key]]
    if problems:
        sys.exit("\n".join(problems))
    print(json.dumps({"messages": len(a["messages"]), "channels": len(a["channels"]), "schemas": len(a["schemas"]),
                      "metadata": len(a["metadata"]), "attachments": len(a["attachments"])}))


def cmd_decode(path):
    decoded = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=False):
            decoded += 1
    print(json.dumps({"decoded": decoded}))


if __name__ == "__main__":
    command, *rest = sys.argv[1:]
    {"compare": cmd_compare, "decode": cmd_decode}[command](*rest)
