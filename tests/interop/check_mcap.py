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

  summary FILE.mcap
      What a viewer sees in a recording scizor-convert exported from episodes: the header
      profile; per topic the message count, schema name and encodings; every message decoded
      with mcap_ros2 (count of failures), header stamps against log times; per image topic the
      formats and the sizes the JPEG SOF (or PNG IHDR) headers give; the first JointState
      position of each JointState topic; the metadata records. Prints one JSON object.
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


def image_size(data):
    """(format, height, width) from a JPEG's SOF segment or a PNG's IHDR; None if neither."""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return ("png", int.from_bytes(data[20:24], "big"), int.from_bytes(data[16:20], "big"))
    if data[:2] != b"\xff\xd8":
        return None
    at = 2
    while at + 4 <= len(data):
        if data[at] != 0xFF:
            return None
        marker = data[at + 1]
        if marker == 0xFF:
            at += 1
            continue
        length = int.from_bytes(data[at + 2:at + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return ("jpeg", int.from_bytes(data[at + 5:at + 7], "big"), int.from_bytes(data[at + 7:at + 9], "big"))
        at += 2 + length
    return None


def cmd_summary(path):
    topics, first_joints, images = {}, {}, {}
    decoded, failures, stamp_mismatches, out_of_order = 0, [], 0, 0
    last_time = -1
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        factory = DecoderFactory()
        decoders = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = topics.setdefault(channel.topic, {"count": 0, "schema": schema.name if schema else None,
                                                  "schema_encoding": schema.encoding if schema else None,
                                                  "message_encoding": channel.message_encoding})
            t["count"] += 1
            if message.log_time < last_time:
                out_of_order += 1
            last_time = message.log_time
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
            try:
                msg = decoders[channel.id](message.data)
            except Exception as e:  # noqa: BLE001 - every failure is reported
                failures.append(f"{channel.topic} at {message.log_time}: {e}")
                continue
            decoded += 1
            if message.publish_time != message.log_time:
                stamp_mismatches += 1
            if hasattr(msg, "header"):
                if msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec != message.log_time:
                    stamp_mismatches += 1
            if schema.name == "sensor_msgs/msg/JointState" and channel.topic not in first_joints:
                first_joints[channel.topic] = {"name": list(msg.name), "position": list(msg.position),
                                               "velocity": list(msg.velocity), "effort": list(msg.effort),
                                               "log_time": message.log_time}
            if schema.name == "sensor_msgs/msg/CompressedImage":
                info = images.setdefault(channel.topic, {"formats": [], "sizes": [], "bad": 0})
                size = image_size(bytes(msg.data))
                if size is None or size[0] != msg.format:
                    info["bad"] += 1
                else:
                    if msg.format not in info["formats"]:
                        info["formats"].append(msg.format)
                    if [size[1], size[2]] not in info["sizes"]:
                        info["sizes"].append([size[1], size[2]])
        metadata = [{"name": m.name, "metadata": dict(m.metadata)} for m in reader.iter_metadata()]
    print(json.dumps({
        "profile": header.profile, "topics": topics, "decoded": decoded, "failures": failures[:20],
        "failure_count": len(failures), "stamp_mismatches": stamp_mismatches, "out_of_order": out_of_order,
        "first_joint_states": first_joints, "images": images, "metadata": metadata,
        "statistics": {"message_count": summary.statistics.message_count if summary and summary.statistics else None,
                       "chunks": len(summary.chunk_indexes) if summary else 0,
                       "compression": sorted({c.compression for c in summary.chunk_indexes}) if summary else []},
    }))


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
    {"compare": cmd_compare, "decode": cmd_decode, "check-prune": cmd_check_prune, "make-poses": cmd_make_poses,
     "summary": cmd_summary}[command](*rest)
