//! Typed fast paths: the common robot messages (standard definitions from
//! ros2/common_interfaces, format-mcap.md §6) read straight off the CDR bytes, without the
//! dynamic [`Value`](super::Value) tree.

use super::*;

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch (`sec * 1e9 + nanosec`).
    pub fn as_nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`; `data` borrows from the message bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<'a> {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    pub data: &'a [u8],
}

/// `sensor_msgs/msg/CompressedImage`; `data` (the encoded file) borrows from the message.
#[derive(Debug, Clone, PartialEq)]
pub struct CompressedImage<'a> {
    pub header: Header,
    pub format: String,
    pub data: &'a [u8],
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// `geometry_msgs/msg/Point` / `Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct MultiArrayDimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct MultiArrayLayout {
    pub dim: Vec<MultiArrayDimension>,
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Float64MultiArray {
    pub layout: MultiArrayLayout,
    pub data: Vec<f64>,
}

/// Attach a static field path to errors of a fast-path step.
trait At<T> {
    fn at(self, name: &'static str) -> R<T>;
}

impl<T> At<T> for R<T> {
    fn at(self, name: &'static str) -> R<T> {
        self.map_err(|e| e.at(Seg::Static(name)))
    }
}

fn fast<'a, T>(type_name: &str, bytes: &'a [u8], f: impl FnOnce(&mut CdrReader<'a>) -> R<T>) -> Result<T, McapError> {
    let mut r = CdrReader::new(bytes)?;
    f(&mut r).map_err(|e| e.into_error(type_name))
}

fn read_time(r: &mut CdrReader<'_>) -> R<Time> {
    Ok(Time { sec: r.i32().at("sec")?, nanosec: r.u32().at("nanosec")? })
}

fn read_header(r: &mut CdrReader<'_>) -> R<Header> {
    (|| {
        let stamp = read_time(r).at("stamp")?;
        let frame_id = r.str_ref(None).at("frame_id")?.to_owned();
        Ok(Header { stamp, frame_id })
    })()
    .at("header")
}

fn read_vec3(r: &mut CdrReader<'_>) -> R<Vector3> {
    Ok(Vector3 { x: r.f64().at("x")?, y: r.f64().at("y")?, z: r.f64().at("z")? })
}

fn read_f64_seq(r: &mut CdrReader<'_>) -> R<Vec<f64>> {
    let n = r.count(0, None)?;
    r.vec_f64(n)
}

fn read_bytes_seq<'a>(r: &mut CdrReader<'a>) -> R<&'a [u8]> {
    let n = r.count(0, None)?;
    r.take(n)
}

/// `sensor_msgs/msg/Image` without the dynamic tree.
pub fn decode_image(bytes: &[u8]) -> Result<Image<'_>, McapError> {
    fast("sensor_msgs/msg/Image", bytes, |r| {
        Ok(Image {
            header: read_header(r)?,
            height: r.u32().at("height")?,
            width: r.u32().at("width")?,
            encoding: r.str_ref(None).at("encoding")?.to_owned(),
            is_bigendian: r.u8().at("is_bigendian")?,
            step: r.u32().at("step")?,
            data: read_bytes_seq(r).at("data")?,
        })
    })
}

/// `sensor_msgs/msg/CompressedImage` without the dynamic tree.
pub fn decode_compressed_image(bytes: &[u8]) -> Result<CompressedImage<'_>, McapError> {
    fast("sensor_msgs/msg/CompressedImage", bytes, |r| {
        Ok(CompressedImage {
            header: read_header(r)?,
            format: r.str_ref(None).at("format")?.to_owned(),
            data: read_bytes_seq(r).at("data")?,
        })
    })
}

/// `sensor_msgs/msg/JointState` without the dynamic tree.
pub fn decode_joint_state(bytes: &[u8]) -> Result<JointState, McapError> {
    fast("sensor_msgs/msg/JointState", bytes, |r| {
        let header = read_header(r)?;
        let n = r.count(4, None).at("name")?;
        let mut name = Vec::with_capacity(n);
        for i in 0..n {
            name.push(r.str_ref(None).map_err(|e| e.at(Seg::Index(i))).at("name")?.to_owned());
        }
        Ok(JointState {
            header,
            name,
            position: read_f64_seq(r).at("position")?,
            velocity: read_f64_seq(r).at("velocity")?,
            effort: read_f64_seq(r).at("effort")?,
        })
    })
}

/// `geometry_msgs/msg/PoseStamped` without the dynamic tree.
pub fn decode_pose_stamped(bytes: &[u8]) -> Result<PoseStamped, McapError> {
    fast("geometry_msgs/msg/PoseStamped", bytes, |r| {
        let header = read_header(r)?;
        let position = read_vec3(r).at("position").at("pose")?;
        let orientation =
            (|| Ok(Quaternion { x: r.f64().at("x")?, y: r.f64().at("y")?, z: r.f64().at("z")?, w: r.f64().at("w")? }))(
            )
            .at("orientation")
            .at("pose")?;
        Ok(PoseStamped { header, pose: Pose { position, orientation } })
    })
}

/// `geometry_msgs/msg/TwistStamped` without the dynamic tree.
pub fn decode_twist_stamped(bytes: &[u8]) -> Result<TwistStamped, McapError> {
    fast("geometry_msgs/msg/TwistStamped", bytes, |r| {
        let header = read_header(r)?;
        let linear = read_vec3(r).at("linear").at("twist")?;
        let angular = read_vec3(r).at("angular").at("twist")?;
        Ok(TwistStamped { header, twist: Twist { linear, angular } })
    })
}

/// `std_msgs/msg/Float64` (its `data`).
pub fn decode_float64(bytes: &[u8]) -> Result<f64, McapError> {
    fast("std_msgs/msg/Float64", bytes, |r| r.f64().at("data"))
}

/// `std_msgs/msg/Float64MultiArray` without the dynamic tree.
pub fn decode_float64_multi_array(bytes: &[u8]) -> Result<Float64MultiArray, McapError> {
    fast("std_msgs/msg/Float64MultiArray", bytes, |r| {
        let layout = (|| {
            let n = r.count(12, None).at("dim")?;
            let mut dim = Vec::with_capacity(n);
            for i in 0..n {
                let d = (|| {
                    Ok(MultiArrayDimension {
                        label: r.str_ref(None).at("label")?.to_owned(),
                        size: r.u32().at("size")?,
                        stride: r.u32().at("stride")?,
                    })
                })()
                .map_err(|e: DataErr| e.at(Seg::Index(i)))
                .at("dim")?;
                dim.push(d);
            }
            Ok(MultiArrayLayout { dim, data_offset: r.u32().at("data_offset")? })
        })()
        .at("layout")?;
        Ok(Float64MultiArray { layout, data: read_f64_seq(r).at("data")? })
    })
}
