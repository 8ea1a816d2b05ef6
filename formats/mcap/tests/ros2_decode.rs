//! Schema-driven ROS 2 CDR decoding over the real MCAP fixtures (fixtures README §2.2, §2.3):
//! every `cdr` message on a `ros2msg` channel must decode, end on its last byte (up to 3 zero
//! bytes of padding), and match the values the fixtures hold. The typed fast paths must agree
//! with the generic decoder.
//!
//! Fixtures: `$SCIZOR_FIXTURES`, else `<crate>/../../../shared/fixtures`. A missing fixture fails.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use scizor_mcap::cdr::{self, ChannelDecoder, DataErrorKind, Value};
use scizor_mcap::ros2msg::{self, ArrayKind, BaseType, PrimitiveType};
use scizor_mcap::McapError;
use serde_json::json;

fn fixtures_dir() -> PathBuf {
    match std::env::var_os("SCIZOR_FIXTURES") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures"),
    }
}

fn open_fixture(rel: &str) -> memmap2::Mmap {
    let path = fixtures_dir().join(rel);
    let file = std::fs::File::open(&path).unwrap_or_else(|e| {
        panic!("fixture missing: {} ({e}); set SCIZOR_FIXTURES to the fixtures folder", path.display())
    });
    // SAFETY: fixtures are read-only files nobody truncates while the test runs.
    unsafe { memmap2::Mmap::map(&file) }.unwrap_or_else(|e| panic!("mmap {}: {e}", path.display()))
}

struct Decoded {
    topic: String,
    schema: String,
    value: Value,
    data: Vec<u8>,
}

/// Decode every `cdr` message of every `ros2msg` channel of one file; panics listing failures.
fn decode_file(rel: &str) -> Vec<Decoded> {
    let map = open_fixture(rel);
    let mut decoders: HashMap<u16, ChannelDecoder> = HashMap::new();
    let mut out = Vec::new();
    let mut failures = Vec::new();
    for (i, msg) in mcap::MessageStream::new(&map).unwrap_or_else(|e| panic!("{rel}: {e}")).enumerate() {
        let msg = msg.unwrap_or_else(|e| panic!("{rel}: message {i}: {e}"));
        let ch = &msg.channel;
        let Some(schema) = ch.schema.as_ref() else {
            continue;
        };
        if ch.message_encoding != "cdr" || schema.encoding != "ros2msg" {
            continue;
        }
        let dec = match decoders.get(&ch.id) {
            Some(d) => d,
            None => {
                let d = ChannelDecoder::for_channel(ch)
                    .unwrap_or_else(|e| panic!("{rel}: schema {} of {}: {e}", schema.name, ch.topic));
                decoders.entry(ch.id).or_insert(d)
            }
        };
        match dec.decode_with_end(&msg.data) {
            Ok((value, end)) => {
                let tail = &msg.data[end..];
                if tail.len() > 3 || tail.iter().any(|&b| b != 0) || (!tail.is_empty() && msg.data.len() % 4 != 0) {
                    failures.push(format!(
                        "{} message {i}: decoded to byte {end} of {}, trailing {tail:?} is not padding",
                        ch.topic,
                        msg.data.len()
                    ));
                }
                out.push(Decoded {
                    topic: ch.topic.clone(),
                    schema: schema.name.clone(),
                    value,
                    data: msg.data.to_vec(),
                });
            }
            Err(e) => failures.push(format!("{} message {i}: {e}", ch.topic)),
        }
    }
    assert!(failures.is_empty(), "{rel}: {} failures:\n{}", failures.len(), failures.join("\n"));
    out
}

fn counts(msgs: &[Decoded]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for d in msgs {
        *m.entry(d.topic.clone()).or_default() += 1;
    }
    m
}

fn expect_counts(msgs: &[Decoded], expected: &[(&str, usize)]) {
    let want: BTreeMap<String, usize> = expected.iter().map(|(t, n)| (t.to_string(), *n)).collect();
    assert_eq!(counts(msgs), want);
}

fn on<'a>(msgs: &'a [Decoded], topic: &'a str) -> impl Iterator<Item = &'a Decoded> + 'a {
    msgs.iter().filter(move |d| d.topic == topic)
}

#[test]
#[should_panic(expected = "fixture missing")]
fn missing_fixture_fails_loudly() {
    open_fixture("mcap/rosbag2/no_such_bag/none.mcap");
}

#[test]
fn talker_strings_and_rosout() {
    let msgs = decode_file("mcap/rosbag2/talker/talker.mcap");
    expect_counts(&msgs, &[("/rosout", 10), ("/topic", 10)]);
    let texts: Vec<String> =
        on(&msgs, "/topic").map(|d| d.value.get("data").and_then(Value::as_str).unwrap().to_string()).collect();
    let want: Vec<String> = (0..10).map(|n| format!("Hello, world! {n}")).collect();
    assert_eq!(texts, want);
    let log: Vec<&Decoded> = on(&msgs, "/rosout").collect();
    assert_eq!(log[0].schema, "rcl_interfaces/msg/Log");
    assert_eq!(
        log[0].value.to_json(),
        json!({
            "stamp": {"sec": 1585866235, "nanosec": 112130688},
            "level": 20,
            "name": "minimal_publisher",
            "msg": "Publishing: 'Hello, world! 0'",
            "file": "/opt/ros2_ws/eloquent/src/ros2/examples/rclcpp/minimal_publisher/lambda.cpp",
            "function": "operator()",
            "line": 38
        })
    );
    // `byte level`: the exact type is kept.
    assert_eq!(log[0].value.get("level"), Some(&Value::U8(20)));
}

#[test]
#[allow(clippy::approx_constant)] // 3.1415 is the fixture's value
fn cdr_test_basic_types_and_arrays() {
    let msgs = decode_file("mcap/rosbag2/cdr_test/cdr_test_0.mcap");
    expect_counts(&msgs, &[("/array_topic", 4), ("/test_topic", 3)]);
    for d in on(&msgs, "/test_topic") {
        assert_eq!(d.data.len(), 52, "BasicTypes is 48 payload bytes + 4 header");
        let v = &d.value;
        assert_eq!(v.get("int32_value"), Some(&Value::I32(123)));
        assert_eq!(v.get("bool_value"), Some(&Value::Bool(false)));
        assert_eq!(v.get("float64_value"), Some(&Value::F64(0.0)));
        assert_eq!(v.get("uint64_value"), Some(&Value::U64(0)));
        assert_eq!(v.get("char_value"), Some(&Value::U8(0)));
    }
    for d in on(&msgs, "/array_topic") {
        let v = &d.value;
        assert_eq!(d.data.len(), 696);
        assert_eq!(v.get("bool_values"), Some(&Value::BoolArray(vec![true, false, true])));
        assert_eq!(v.get("byte_values"), Some(&Value::Bytes(vec![0, 0, 0])));
        assert_eq!(
            v.get("string_values").unwrap().to_json(),
            json!(["Complex Hello1", "Complex Hello2", "Complex Hello3"])
        );
        assert_eq!(v.get("float32_values_default"), Some(&Value::F32Array(vec![1.125, 0.0, -1.125])));
        assert_eq!(v.get("float64_values_default"), Some(&Value::F64Array(vec![3.1415, 0.0, -3.1415])));
        assert_eq!(v.get("int8_values_default"), Some(&Value::I8Array(vec![0, 127, -128])));
        assert_eq!(v.get("int16_values_default"), Some(&Value::I16Array(vec![0, 32767, -32768])));
        assert_eq!(v.get("uint16_values_default"), Some(&Value::U16Array(vec![0, 1, 65535])));
        assert_eq!(v.get("int32_values_default"), Some(&Value::I32Array(vec![0, i32::MAX, i32::MIN])));
        assert_eq!(v.get("uint32_values_default"), Some(&Value::U32Array(vec![0, 1, u32::MAX])));
        assert_eq!(v.get("int64_values_default"), Some(&Value::I64Array(vec![0, i64::MAX, i64::MIN])));
        assert_eq!(v.get("uint64_values_default"), Some(&Value::U64Array(vec![0, 1, u64::MAX])));
        assert_eq!(v.get("byte_values_default"), Some(&Value::Bytes(vec![0, 1, 255])));
        assert_eq!(v.get("char_values_default"), Some(&Value::Bytes(vec![0, 1, 127])));
        assert_eq!(v.get("string_values_default").unwrap().to_json(), json!(["", "max value", "min value"]));
        // Constants-only message: no fields on the wire but its dummy byte; constants are not fields.
        assert_eq!(v.get("constants_values").unwrap().to_json(), json!([{}, {}, {}]));
        let defaults = v.path("defaults_values.2").unwrap();
        assert_eq!(defaults.get("int64_value"), Some(&Value::I64(-40000000)));
        assert_eq!(defaults.get("float32_value"), Some(&Value::F32(1.125)));
        assert_eq!(defaults.get("uint8_value"), Some(&Value::U8(200)));
        assert_eq!(v.path("basic_types_values.1.int32_value"), Some(&Value::I32(0)));
        assert_eq!(v.get("alignment_check"), Some(&Value::I32(0)));
    }
}

#[test]
fn convert_a_and_b_empty_basic_types_strings() {
    let a = decode_file("mcap/rosbag2/convert_a/rewriter_a_0.mcap");
    expect_counts(&a, &[("a_empty", 100), ("b_basictypes", 50)]);
    for d in on(&a, "a_empty") {
        assert_eq!(d.data, [0, 1, 0, 0, 0], "Empty = header + the dummy member byte");
        assert_eq!(d.value, Value::Struct(vec![]));
    }
    for d in on(&a, "b_basictypes") {
        assert_eq!(d.value.get("uint8_value"), Some(&Value::U8(100)));
        assert_eq!(d.value.get("int32_value"), Some(&Value::I32(0)));
    }
    let b = decode_file("mcap/rosbag2/convert_b/rewriter_b_0.mcap");
    expect_counts(&b, &[("a_empty", 25), ("c_strings", 50)]);
    for (n, d) in on(&b, "c_strings").enumerate() {
        let v = &d.value;
        assert_eq!(v.get("string_value").and_then(Value::as_str), Some(format!("stringval{n}").as_str()));
        assert_eq!(v.get("string_value_default3").and_then(Value::as_str), Some("Hello\"world!"));
        assert_eq!(v.get("bounded_string_value_default4").and_then(Value::as_str), Some("Hello'world!"));
        assert_eq!(v.get("bounded_string_value").and_then(Value::as_str), Some(""));
        assert!(v.get("STRING_CONST").is_none(), "constants are not fields");
    }
}

#[test]
fn service_events_with_srv_text_schemas() {
    // rosbag2 stored the .srv text (request --- response) as the schema of *_Event channels;
    // the payload is ServiceEventInfo + request[<=1] + response[<=1].
    let msgs = decode_file("mcap/rosbag2/bag_with_topics_and_service_events/bag_with_topics_and_service_events.mcap");
    expect_counts(
        &msgs,
        &[
            ("/test_service1/_service_event", 4),
            ("/test_service2/_service_event", 4),
            ("/test_topic1", 1),
            ("/test_topic2", 1),
        ],
    );
    let ev: Vec<&Decoded> = on(&msgs, "/test_service1/_service_event").collect();
    assert_eq!(ev[0].schema, "test_msgs/srv/BasicTypes_Event");
    assert_eq!(ev[0].value.path("info.event_type"), Some(&Value::U8(0)));
    assert_eq!(ev[0].value.path("info.sequence_number"), Some(&Value::I64(1)));
    assert_eq!(ev[0].value.path("info.stamp.sec"), Some(&Value::I32(1699345836)));
    assert_eq!(ev[0].value.path("info.client_gid").and_then(Value::array_len), Some(16));
    assert_eq!(ev[0].value.get("request").and_then(Value::array_len), Some(1));
    assert_eq!(ev[0].value.get("response").and_then(Value::array_len), Some(0));
    assert_eq!(ev[1].value.path("info.event_type"), Some(&Value::U8(3)));
    assert_eq!(ev[1].value.path("response.0.string_value").and_then(Value::as_str), Some(""));
    for d in on(&msgs, "/test_topic1") {
        assert_eq!(d.value.get("string_value_default1").and_then(Value::as_str), Some("Hello world!"));
    }
}

#[test]
fn cpp_bags_parameter_events_and_add_two_ints() {
    let t = decode_file("mcap/rosbag2/cpp_bags/only_topics.mcap");
    expect_counts(&t, &[("/parameter_events", 7)]);
    let first = &t[0].value;
    assert_eq!(first.get("node").and_then(Value::as_str), Some("/introspection_client"));
    assert_eq!(first.path("new_parameters.0.name").and_then(Value::as_str), Some("use_sim_time"));
    assert_eq!(first.path("new_parameters.0.value.type"), Some(&Value::U8(1)));
    assert_eq!(first.path("new_parameters.0.value.byte_array_value"), Some(&Value::Bytes(vec![])));

    let s = decode_file("mcap/rosbag2/cpp_bags/only_services.mcap");
    expect_counts(&s, &[("/add_two_ints/_service_event", 12)]);
    assert_eq!(s[0].value.path("request.0").unwrap().to_json(), json!({"a": 1, "b": 3}));
    assert_eq!(s[1].value.path("response.0").unwrap().to_json(), json!({"sum": 4}));

    let ts = decode_file("mcap/rosbag2/cpp_bags/topics_and_services.mcap");
    expect_counts(&ts, &[("/add_two_ints/_service_event", 6), ("/parameter_events", 7)]);
}

#[test]
fn split_bags_wbag_and_multiple_files() {
    let per_file = [1246, 1240, 1240, 1240, 1108];
    let mut total = 0;
    for (i, want) in per_file.iter().enumerate() {
        let msgs = decode_file(&format!("mcap/rosbag2/wbag/wbag_{i}.mcap"));
        assert_eq!(msgs.len(), *want, "wbag_{i}");
        assert_eq!(counts(&msgs).len(), 8);
        assert!(msgs
            .iter()
            .all(|d| d.schema == "std_msgs/msg/String" && d.value.get("data").and_then(Value::as_str).is_some()));
        total += msgs.len();
    }
    assert_eq!(total, 6074);
    for (i, want) in [1324, 1324, 529].iter().enumerate() {
        let msgs = decode_file(&format!("mcap/rosbag2/multiple_files/multiple_files_{i}.mcap"));
        expect_counts(&msgs, &[("/chatter", *want)]);
    }
}

#[test]
fn two_part_schema_name() {
    let msgs = decode_file("mcap/rosbag2/test_bag_for_seek/test_bag_for_seek_0.mcap");
    expect_counts(&msgs, &[("topic1", 5)]);
    assert_eq!(msgs[0].schema, "test_msgs/BasicTypes");
    let ints: Vec<i128> = msgs.iter().map(|d| d.value.get("int32_value").and_then(Value::as_i128).unwrap()).collect();
    assert_eq!(ints, [1, 2, 3, 4, 5]);
}

#[test]
fn wrong_message_encoding_is_refused() {
    let map = open_fixture("mcap/rosbag2/wrong_rmw_test/wrong_rmw_test_0.mcap");
    let mut n = 0;
    for msg in mcap::MessageStream::new(&map).unwrap() {
        let msg = msg.unwrap();
        assert_eq!(msg.channel.message_encoding, "wrong_format");
        let e = ChannelDecoder::for_channel(&msg.channel).unwrap_err();
        assert!(matches!(&e, McapError::UnsupportedMessageEncoding(enc) if enc == "wrong_format"), "{e}");
        assert!(e.to_string().contains("`wrong_format` is not `cdr`"), "{e}");
        let e = cdr::decode_for_channel(&msg.channel, &msg.data).unwrap_err();
        assert!(matches!(e, McapError::UnsupportedMessageEncoding(_)));
        n += 1;
    }
    assert_eq!(n, 7);
    let e = ChannelDecoder::new("cdr", "a/B", "ros2idl", b"").unwrap_err();
    assert!(matches!(e, McapError::UnsupportedSchemaEncoding { .. }), "{e}");
}

#[test]
fn rerun_sensor_msgs_and_fast_paths() {
    let msgs = decode_file("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap");
    assert_eq!(msgs.len(), 194);
    let c = counts(&msgs);
    assert_eq!(c["/rosout"], 117);
    assert_eq!(c["/joint_state"], 15);
    assert_eq!(c["/image"], 1);
    assert_eq!(c["/compressed_image"], 1);
    assert_eq!(c.len(), 28, "28 channels with messages (32 in the summary)");

    // JointState: generic tree, fast path, agreement on all 15.
    let js: Vec<&Decoded> = on(&msgs, "/joint_state").collect();
    let v = &js[0].value;
    assert_eq!(v.get("position"), Some(&Value::F64Array(vec![0.0, 1.3, -0.2, 0.1])));
    assert_eq!(v.get("velocity"), Some(&Value::F64Array(vec![0.5, -0.0, 0.8, 0.0])));
    assert_eq!(v.get("effort"), Some(&Value::F64Array(vec![2.0, 4.5, 1.2, 0.5])));
    assert_eq!(v.path("header.stamp.sec"), Some(&Value::I32(1757502239)));
    assert_eq!(v.path("header.stamp.nanosec"), Some(&Value::U32(709764991)));
    assert_eq!(
        v.get("name").unwrap().to_json(),
        json!(["shoulder_joint", "elbow_joint", "wrist_joint", "gripper_joint"])
    );
    for d in &js {
        let f = cdr::decode_joint_state(&d.data).unwrap();
        assert_eq!(f.position, d.value.get("position").and_then(Value::as_f64_slice).unwrap());
        assert_eq!(f.velocity, d.value.get("velocity").and_then(Value::as_f64_slice).unwrap());
        assert_eq!(f.effort, d.value.get("effort").and_then(Value::as_f64_slice).unwrap());
        assert_eq!(json!(f.name), d.value.get("name").unwrap().to_json());
        check_header(&f.header, &d.value);
    }
    let f = cdr::decode_joint_state(&js[0].data).unwrap();
    assert_eq!(f.header.stamp.as_nanos(), 1757502239709764991);
    assert_eq!(f.velocity[1].to_bits(), (-0.0f64).to_bits(), "-0.0 kept");

    // Image.
    let img = on(&msgs, "/image").next().unwrap();
    let f = cdr::decode_image(&img.data).unwrap();
    assert_eq!((f.height, f.width, f.encoding.as_str(), f.step, f.data.len()), (480, 640, "rgb8", 1920, 921600));
    assert_eq!(f.is_bigendian, 0);
    let g = &img.value;
    assert_eq!(g.get("height"), Some(&Value::U32(f.height)));
    assert_eq!(g.get("width"), Some(&Value::U32(f.width)));
    assert_eq!(g.get("encoding").and_then(Value::as_str), Some(f.encoding.as_str()));
    assert_eq!(g.get("is_bigendian"), Some(&Value::U8(f.is_bigendian)));
    assert_eq!(g.get("step"), Some(&Value::U32(f.step)));
    assert_eq!(g.get("data").and_then(Value::as_bytes), Some(f.data));
    check_header(&f.header, g);

    // CompressedImage.
    let ci = on(&msgs, "/compressed_image").next().unwrap();
    let f = cdr::decode_compressed_image(&ci.data).unwrap();
    assert_eq!((f.format.as_str(), f.data.len()), ("jpeg", 361069));
    assert_eq!(&f.data[..3], [0xFF, 0xD8, 0xFF], "a JPEG file");
    assert_eq!(ci.value.get("format").and_then(Value::as_str), Some("jpeg"));
    assert_eq!(ci.value.get("data").and_then(Value::as_bytes), Some(f.data));
    check_header(&f.header, &ci.value);

    // A few more types, spot checks of values the generic decoder must get right.
    let imu = &on(&msgs, "/imu").next().unwrap().value;
    assert_eq!(imu.path("linear_acceleration.z"), Some(&Value::F64(9.81)));
    assert_eq!(imu.path("orientation.w"), Some(&Value::F64(1.0)));
    assert_eq!(imu.get("orientation_covariance").and_then(Value::array_len), Some(9));
    let cam = &on(&msgs, "/camera_info").next().unwrap().value;
    assert_eq!(cam.get("distortion_model").and_then(Value::as_str), Some("plumb_bob"));
    assert_eq!(cam.get("k"), Some(&Value::F64Array(vec![500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0])));
    let gps = &on(&msgs, "/nav_sat_fix/gps").next().unwrap().value;
    assert_eq!(gps.path("status.status"), Some(&Value::I8(0)));
    assert_eq!(gps.path("status.service"), Some(&Value::U16(1)));
    let joy = &on(&msgs, "/joy").next().unwrap().value;
    assert_eq!(joy.get("buttons"), Some(&Value::I32Array(vec![0, 1, 0, 1, 0, 0])));
    let mdof = &on(&msgs, "/multi_dof_joint_state").next().unwrap().value;
    assert_eq!(mdof.path("transforms.0.translation.z"), Some(&Value::F64(3.0)));
    assert_eq!(mdof.path("twist.0.angular.z"), Some(&Value::F64(0.03)));
}

fn check_header(h: &cdr::Header, v: &Value) {
    assert_eq!(v.path("header.stamp.sec"), Some(&Value::I32(h.stamp.sec)));
    assert_eq!(v.path("header.stamp.nanosec"), Some(&Value::U32(h.stamp.nanosec)));
    assert_eq!(v.path("header.frame_id").and_then(Value::as_str), Some(h.frame_id.as_str()));
}

/// Every proper prefix of a real message must fail with an error, never panic or succeed.
#[test]
fn truncated_messages_fail_with_path_and_offset() {
    let mut checked = 0;
    for rel in ["mcap/rosbag2/cdr_test/cdr_test_0.mcap", "mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap"] {
        let map = open_fixture(rel);
        let mut seen: HashMap<u16, ChannelDecoder> = HashMap::new();
        for msg in mcap::MessageStream::new(&map).unwrap() {
            let msg = msg.unwrap();
            if seen.contains_key(&msg.channel.id) || msg.data.len() > 4096 {
                continue;
            }
            let dec = ChannelDecoder::for_channel(&msg.channel).unwrap();
            let (_, end) = dec.decode_with_end(&msg.data).unwrap();
            for cut in 0..end {
                match dec.decode(&msg.data[..cut]) {
                    Err(McapError::Encapsulation(_)) if cut < 4 => {}
                    Err(McapError::Data { offset, .. }) => {
                        assert!(offset <= cut, "{offset} > {cut}")
                    }
                    other => panic!("{} cut at {cut} of {end}: {other:?}", msg.channel.topic),
                }
                checked += 1;
            }
            seen.insert(msg.channel.id, dec);
        }
    }
    assert!(checked > 3000, "{checked}");

    // The error names the field path and the offset.
    let map = open_fixture("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap");
    let msg = mcap::MessageStream::new(&map)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == "/joint_state")
        .unwrap();
    let dec = ChannelDecoder::for_channel(&msg.channel).unwrap();
    let cut = msg.data.len() - 8; // inside effort[3]
    let e = dec.decode(&msg.data[..cut]).unwrap_err();
    let McapError::Data { path, offset, kind, type_name } = &e else { panic!("{e}") };
    assert_eq!((type_name.as_str(), path.as_str()), ("sensor_msgs/msg/JointState", "effort"));
    assert_eq!(*offset, msg.data.len() - 32, "{e}");
    assert!(matches!(kind, DataErrorKind::Eof { needed: 32, available: 24 }), "{kind:?}");
    assert!(e.to_string().contains("field `effort` at byte"), "{e}");
    let fe = cdr::decode_joint_state(&msg.data[..cut]).unwrap_err();
    assert_eq!(format!("{fe:?}"), format!("{e:?}"), "fast path reports the same error");
    let e = dec.decode(&msg.data[..20]).unwrap_err();
    assert!(e.to_string().contains("header.frame_id"), "{e}");

    // A string without its NUL.
    let mut bad = msg.data.to_vec();
    let i = 4 + 8 + 4 + "base_link".len(); // the NUL of frame_id
    assert_eq!(bad[i], 0);
    bad[i] = b'!';
    let e = dec.decode(&bad).unwrap_err();
    let McapError::Data { path, offset, kind: DataErrorKind::BadString(_), .. } = &e else { panic!("{e}") };
    assert_eq!((path.as_str(), *offset), ("header.frame_id", 12));

    // A corrupt sequence count must not allocate or panic.
    let mut huge = msg.data.to_vec();
    let name_count = 4 + 8 + 4 + 12; // after the padded frame_id
    assert_eq!(huge[name_count], 4);
    huge[name_count..name_count + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = dec.decode(&huge).unwrap_err();
    assert!(e.to_string().contains("`name`"), "{e}");
}

#[test]
fn encapsulation_kinds() {
    let reg = ros2msg::parse_schema("std_msgs/msg/Float64", "float64 data\n").unwrap();
    let mut le = vec![0, 1, 0, 0];
    le.extend(1.5f64.to_le_bytes());
    let mut be = vec![0, 0, 0, 0];
    be.extend(1.5f64.to_be_bytes());
    assert_eq!(
        cdr::decode(&reg, "std_msgs/Float64", &le).unwrap(),
        cdr::decode(&reg, "std_msgs/Float64", &be).unwrap()
    );
    for id in [2u8, 3, 6, 7, 10, 11] {
        let mut p = le.clone();
        p[1] = id;
        let e = cdr::decode(&reg, "std_msgs/msg/Float64", &p).unwrap_err();
        assert!(matches!(e, McapError::Encapsulation(_)), "{e}");
        assert!(cdr::decode_float64(&p).is_err());
    }
    // An empty message with or without its dummy byte.
    let empty = ros2msg::parse_schema("test_msgs/msg/Empty", "").unwrap();
    for p in [&[0u8, 1, 0, 0, 0][..], &[0, 1, 0, 0][..], &[][..]] {
        assert_eq!(cdr::decode(&empty, "test_msgs/msg/Empty", p).unwrap(), Value::Struct(vec![]));
    }
    assert!(matches!(cdr::decode(&empty, "test_msgs/msg/Other", &[0, 1, 0, 0]), Err(McapError::UnknownType(_))));
}

// ---------------------------------------------------------------------------------------------
// Types with no real bag in the fixtures: a small CDR writer, both byte orders.

struct W {
    buf: Vec<u8>,
    le: bool,
}

impl W {
    fn new(le: bool) -> Self {
        W { buf: vec![0, le as u8, 0, 0], le }
    }
    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        let b = if self.le { v.to_le_bytes() } else { v.to_be_bytes() };
        self.buf.extend(b);
        self
    }
    fn i32(&mut self, v: i32) -> &mut Self {
        self.u32(v as u32)
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        let b = if self.le { v.to_le_bytes() } else { v.to_be_bytes() };
        self.buf.extend(b);
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend(s.as_bytes());
        self.buf.push(0);
        self
    }
    fn header(&mut self, sec: i32, nanosec: u32, frame: &str) -> &mut Self {
        self.i32(sec).u32(nanosec).string(frame)
    }
}

const SEP: &str = "================================================================================";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(&format!("\n{SEP}\nMSG: {name}\n{text}"));
    }
    s
}

const HEADER: (&str, &str) =
    ("std_msgs/Header", "# Standard metadata\nbuiltin_interfaces/Time stamp\nstring frame_id\n");
const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");

#[test]
fn pose_twist_float64_multiarray_fast_paths_agree() {
    let pose_schema = with_deps(
        "std_msgs/Header header\nPose pose\n",
        &[
            HEADER,
            TIME,
            ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
            ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
            ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
        ],
    );
    let twist_schema = with_deps(
        "std_msgs/Header header\nTwist twist\n",
        &[
            HEADER,
            TIME,
            ("geometry_msgs/Twist", "Vector3  linear\nVector3  angular\n"),
            ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        ],
    );
    let fma_schema = with_deps(
        "MultiArrayLayout  layout        # specification of data layout\nfloat64[]         data          # array of data\n",
        &[
            ("std_msgs/MultiArrayLayout", "MultiArrayDimension[] dim # Array of dimension properties\nuint32 data_offset        # padding elements at front of data\n"),
            ("std_msgs/MultiArrayDimension", "string label   # label of given dimension\nuint32 size    # size of given dimension (in type units)\nuint32 stride  # stride of given dimension\n"),
        ],
    );
    for le in [true, false] {
        // frame "odom" (len 5): the pose floats must be padded to 8.
        let mut w = W::new(le);
        w.header(10, 20, "odom");
        for x in [1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 0.9] {
            w.f64(x);
        }
        let dec =
            ChannelDecoder::new("cdr", "geometry_msgs/msg/PoseStamped", "ros2msg", pose_schema.as_bytes()).unwrap();
        let g = dec.decode(&w.buf).unwrap();
        let f = cdr::decode_pose_stamped(&w.buf).unwrap();
        assert_eq!(f.pose.position.z, 3.0);
        assert_eq!(f.pose.orientation.w, 0.9);
        assert_eq!(
            g.to_json(),
            json!({"header": {"stamp": {"sec": f.header.stamp.sec, "nanosec": f.header.stamp.nanosec}, "frame_id": f.header.frame_id},
                   "pose": {"position": {"x": f.pose.position.x, "y": f.pose.position.y, "z": f.pose.position.z},
                            "orientation": {"x": f.pose.orientation.x, "y": f.pose.orientation.y, "z": f.pose.orientation.z, "w": f.pose.orientation.w}}})
        );
        assert_eq!(f.header.frame_id, "odom");

        let mut w = W::new(le);
        w.header(-1, 999_999_999, "base_link_long");
        for x in [0.5, -0.5, 0.0, 0.01, 0.02, -0.03] {
            w.f64(x);
        }
        let dec =
            ChannelDecoder::new("cdr", "geometry_msgs/msg/TwistStamped", "ros2msg", twist_schema.as_bytes()).unwrap();
        let g = dec.decode(&w.buf).unwrap();
        let f = cdr::decode_twist_stamped(&w.buf).unwrap();
        assert_eq!(f.header.stamp.sec, -1);
        assert_eq!(
            g.to_json(),
            json!({"header": {"stamp": {"sec": -1, "nanosec": 999_999_999}, "frame_id": "base_link_long"},
                   "twist": {"linear": {"x": f.twist.linear.x, "y": f.twist.linear.y, "z": f.twist.linear.z},
                             "angular": {"x": f.twist.angular.x, "y": f.twist.angular.y, "z": f.twist.angular.z}}})
        );
        assert_eq!(f.twist.angular.z, -0.03);

        let mut w = W::new(le);
        w.f64(-2.25);
        let reg = ros2msg::parse_schema("std_msgs/msg/Float64", "float64 data\n").unwrap();
        assert_eq!(cdr::decode(&reg, "std_msgs/msg/Float64", &w.buf).unwrap().get("data"), Some(&Value::F64(-2.25)));
        assert_eq!(cdr::decode_float64(&w.buf).unwrap(), -2.25);

        let mut w = W::new(le);
        w.u32(2).string("rows").u32(2).u32(6).string("joint").u32(3).u32(3).u32(0);
        w.u32(6);
        for x in [1.0, 2.0, 3.0, 4.0, 5.0, 6.5] {
            w.f64(x);
        }
        let dec =
            ChannelDecoder::new("cdr", "std_msgs/msg/Float64MultiArray", "ros2msg", fma_schema.as_bytes()).unwrap();
        let g = dec.decode(&w.buf).unwrap();
        let f = cdr::decode_float64_multi_array(&w.buf).unwrap();
        assert_eq!(f.data, [1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        assert_eq!(g.get("data").and_then(Value::as_f64_slice), Some(&f.data[..]));
        assert_eq!(f.layout.dim.len(), 2);
        assert_eq!(
            g.get("layout").unwrap().to_json(),
            json!({"dim": [{"label": "rows", "size": 2, "stride": 6}, {"label": "joint", "size": 3, "stride": 3}], "data_offset": 0})
        );
        assert_eq!(f.layout.dim[1].label, "joint");
    }
}

// ---------------------------------------------------------------------------------------------
// Schema parsing details

#[test]
fn schema_registry_from_real_files() {
    let map = open_fixture("mcap/rosbag2/cdr_test/cdr_test_0.mcap");
    let summary = mcap::Summary::read(&map).unwrap().unwrap();
    let schema = summary.schemas.values().find(|s| s.name == "test_msgs/msg/Arrays").unwrap();
    let reg = ros2msg::parse_schema(&schema.name, std::str::from_utf8(&schema.data).unwrap()).unwrap();
    let arrays = reg.get("test_msgs/Arrays").unwrap();
    assert_eq!(arrays.name, "test_msgs/msg/Arrays");
    assert_eq!(arrays.fields.len(), 32);
    let bt = &arrays.fields[14];
    assert_eq!(&*bt.name, "basic_types_values");
    assert_eq!(bt.ty.base, BaseType::Message("test_msgs/msg/BasicTypes".into()));
    assert_eq!(bt.ty.array, ArrayKind::Fixed(3));
    let consts = reg.get("test_msgs/msg/Constants").unwrap();
    assert!(consts.fields.is_empty());
    assert_eq!(consts.constants.len(), 13);
    assert_eq!(consts.constants[7].name, "INT16_CONST");
    assert_eq!(consts.constants[7].value, "-1000");
    assert_eq!(consts.constants[7].ty, BaseType::Primitive(PrimitiveType::Int16));

    let map = open_fixture("mcap/rosbag2/convert_b/rewriter_b_0.mcap");
    let summary = mcap::Summary::read(&map).unwrap().unwrap();
    let schema = summary.schemas.values().find(|s| s.name == "test_msgs/msg/Strings").unwrap();
    let reg = ros2msg::parse_schema(&schema.name, std::str::from_utf8(&schema.data).unwrap()).unwrap();
    let d = reg.main().unwrap();
    assert_eq!(d.fields.len(), 12);
    assert_eq!(d.fields[6].ty.base, BaseType::String { bound: Some(22) });
    assert_eq!(d.constants[0].name, "STRING_CONST");
    assert_eq!(d.constants[0].value, "Hello world!");
}

#[test]
fn schema_syntax() {
    let text = with_deps(
        "Header header      # ROS 1 style: std_msgs/Header\n\
         int32 FOO=3\n\
         string BAR = 'a # not a comment'\n\
         int32 x 5\n\
         wstring w\n\
         string<=5[<=2] s\n\
         Part[] parts\n\
         builtin_interfaces/Duration d\n\
         uint8[4] raw\n",
        &[("my_pkg/Part", "float32 v\n"), HEADER],
    );
    let reg = ros2msg::parse_schema("my_pkg/msg/Thing", &text).unwrap();
    let d = reg.get("my_pkg/Thing").unwrap();
    let names: Vec<&str> = d.fields.iter().map(|f| &*f.name).collect();
    assert_eq!(names, ["header", "x", "w", "s", "parts", "d", "raw"]);
    assert_eq!(d.fields[0].ty.to_string(), "std_msgs/msg/Header");
    assert_eq!(d.fields[3].ty.to_string(), "string<=5[<=2]");
    assert_eq!(d.fields[4].ty.to_string(), "my_pkg/msg/Part[]");
    assert_eq!(d.fields[5].ty.to_string(), "builtin_interfaces/msg/Duration", "built-in known without MSG:");
    assert_eq!(d.constants[1].value, "a # not a comment");

    // Decode one: header, x, wstring "hé", s, two parts, d, raw.
    let mut w = W::new(true);
    w.header(1, 2, "f").i32(5);
    w.u32(2).u32('h' as u32).u32('é' as u32);
    w.u32(2).string("ab").string("cde");
    w.u32(2);
    w.buf.extend(1.5f32.to_le_bytes());
    w.buf.extend(2.5f32.to_le_bytes());
    w.i32(7).u32(8);
    w.buf.extend([9, 8, 7, 6]);
    let v = cdr::decode(&reg, "my_pkg/msg/Thing", &w.buf).unwrap();
    assert_eq!(
        v.to_json(),
        json!({"header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "f"}, "x": 5, "w": "hé",
               "s": ["ab", "cde"], "parts": [{"v": 1.5}, {"v": 2.5}], "d": {"sec": 7, "nanosec": 8},
               "raw": [9, 8, 7, 6]})
    );
    // Bounds are enforced.
    let mut over = W::new(true);
    over.header(1, 2, "f").i32(5).u32(0).u32(3);
    let e = cdr::decode(&reg, "my_pkg/msg/Thing", &over.buf).unwrap_err();
    assert!(
        matches!(&e, McapError::Data { path, kind: DataErrorKind::BoundExceeded { len: 3, bound: 2 }, .. } if path == "s"),
        "{e}"
    );

    // Errors name the type and the line.
    let e =
        ros2msg::parse_schema("a/msg/B", &with_deps("int32 x\n", &[("a/C", "int32 ok\nfloat99 bad\n")])).unwrap_err();
    assert!(matches!(&e, McapError::SchemaUnknownType { type_name, line: 6, .. } if type_name == "a/msg/C"), "{e}");
    let e = ros2msg::parse_schema("a/msg/B", "int32 x\nint32[x] y\n").unwrap_err();
    assert!(e.to_string().contains("a/msg/B, line 2"), "{e}");
    let e = ros2msg::parse_schema("a/msg/B", &format!("int32 x\n{SEP}\nIDL: a/msg/C\n")).unwrap_err();
    assert!(e.to_string().contains("ros2idl"), "{e}");
    let e = ros2msg::parse_schema("a/msg/B", "a/B inner\n").unwrap_err();
    assert!(matches!(e, McapError::Recursive(_)), "{e}");
}
