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

  check-prune IN OUT PLAN.json REFERENCE_TOPIC
      OUT is IN pruned by the plan (`prune --plan-out`) of a mapping whose ticks are the log
      times of REFERENCE_TOPIC in one episode: frames no segment covers are removed, a removed
      run [a, b) drops the messages of every topic with log time in [tick[a], tick[b]) (or to
      the end of the recording). Checks per-topic message counts and that every kept message,
      schema, channel (empty ones too), metadata record and attachment is there unchanged.

  make-poses OUT.mcap
      Writes a small ROS 2 recording with mcap_ros2's writer: 20 geometry_msgs/PoseStamped on
      /eef_pose at 10 Hz moving +1 cm in x and +0.1 rad in yaw per step, and a std_msgs/Float64
      gripper on /gripper (1.0 for 10 steps, then 0.0), 1 us after each pose.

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


def cmd_check_prune(in_path, out_path, plan_path, reference_topic):
    a, b = content(in_path), content(out_path)
    plan = json.load(open(plan_path))
    topic_of = {cid: c[0] for cid, c in a["channels"].items()}
    ticks = sorted(m[2] for m in a["messages"] if topic_of[m[0]] == reference_topic)
    covered = [False] * len(ticks)
    for segment in plan["segments"]:
        for frame in range(segment["start"], segment["end"]):
            covered[frame] = True
    removed, frame = [], 0
    while frame < len(ticks):
        if covered[frame]:
            frame += 1
            continue
        start = frame
        while frame < len(ticks) and not covered[frame]:
            frame += 1
        removed.append((ticks[start], ticks[frame] if frame < len(ticks) else float("inf")))
    expected = [m for m in a["messages"] if not any(lo <= m[2] < hi for lo, hi in removed)]
    problems = []
    if b["messages"] != expected:
        problems.append(f"messages: {len(b['messages'])} written, {len(expected)} expected after removing {removed}")
    for key in ("profile", "schemas", "channels", "metadata", "attachments"):
        if a[key] != b[key]:
            problems.append(f"{key} differ")
    if problems:
        sys.exit("\n".join(problems))
    counts = {}
    for m in b["messages"]:
        counts[topic_of[m[0]]] = counts.get(topic_of[m[0]], 0) + 1
    print(json.dumps({"removed_ranges": len(removed), "messages_in": len(a["messages"]), "messages_out": len(b["messages"]),
                      "per_topic": counts}))


POSE_STAMPED = """std_msgs/Header header
Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w"""


def cmd_make_poses(out_path):
    import math
    from mcap_ros2.writer import Writer

    with open(out_path, "wb") as f:
        writer = Writer(f)
        pose = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        grip = writer.register_msgdef("std_msgs/msg/Float64", "float64 data")
        for i in range(20):
            t = 1_000_000_000 + i * 100_000_000
            yaw = 0.1 * i
            message = {"header": {"stamp": {"sec": 1, "nanosec": i}, "frame_id": "base"},
                       "pose": {"position": {"x": 0.01 * i, "y": 0.0, "z": 0.5},
                                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}}
            writer.write_message("/eef_pose", pose, message, log_time=t, publish_time=t)
            writer.write_message("/gripper", grip, {"data": 1.0 if i < 10 else 0.0}, log_time=t + 1000, publish_time=t + 1000)
        writer.finish()
    print(json.dumps({"out": out_path}))


if __name__ == "__main__":
    command, *rest = sys.argv[1:]
    {"compare": cmd_compare, "decode": cmd_decode, "check-prune": cmd_check_prune, "make-poses": cmd_make_poses}[command](*rest)
