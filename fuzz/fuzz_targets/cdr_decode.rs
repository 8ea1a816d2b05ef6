//! CDR payloads against ROS 2 message definitions of every shape the decoder handles: strings,
//! bounded and unbounded sequences, fixed arrays, nested types, both byte orders. The first
//! byte picks the definition.
#![no_main]
use libfuzzer_sys::fuzz_target;
use scizor_mcap::cdr::ChannelDecoder;

const SCHEMAS: &[(&str, &str)] = &[
    (
        "test_msgs/msg/Joints",
        "builtin_interfaces/Time stamp\nstring[] name\nfloat64[] position\nfloat64[<=3] velocity\nfloat32[4] effort\n\
         ================================================================================\n\
         MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
    ),
    (
        "test_msgs/msg/Mixed",
        "bool flag\nbyte b\nchar c\nint8 i8\nuint16 u16\nint64 i64\nuint64 u64\nstring<=8 short\nwstring wide\n\
         uint8[] blob\ntest_msgs/Point[] points\ntest_msgs/Point[2] pair\n\
         ================================================================================\n\
         MSG: test_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n",
    ),
    ("test_msgs/msg/Empty", ""),
];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, payload)) = data.split_first() else { return };
    let (name, schema) = SCHEMAS[pick as usize % SCHEMAS.len()];
    let decoder = ChannelDecoder::new("cdr", name, "ros2msg", schema.as_bytes()).expect("the definitions parse");
    if let Ok(value) = decoder.decode(payload) {
        let _ = value.to_json();
    }
});
