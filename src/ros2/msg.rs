//! The ROS 2 messages the project writes and reads, as plain serde types
//! whose fields follow the `.msg` definitions of ROS 2 Humble field by field
//! and in order, so that serde's field order is the CDR order: OMG CDR
//! (CORBA 3.4, 9.3 "CDR Transfer Syntax"; DDS-XTypes 1.2, 7.4.1 "plain
//! CDR") writes a struct as its members in declaration order, each primitive
//! aligned to its own size from the start of the payload, a string as a
//! uint32 length counting a terminating NUL then the bytes and the NUL, a
//! sequence as a uint32 count then its elements, and a fixed array (`k`,
//! `r`, `p` of `CameraInfo`) as its elements alone. The `cdr-encoding` crate
//! (the serializer of RustDDS) applies those rules; [`to_cdr`] adds the
//! 4-byte encapsulation header a rosbag2 MCAP payload starts with.
//!
//! Each type's `DEFINITION` is its `.msg` text, and [`schema`] joins a
//! message's definition with those of the types it uses, as the `ros2msg`
//! schema encoding of MCAP has it.

use byteorder::LittleEndian;
use serde::{Deserialize, Serialize};

/// A message type: its ROS 2 name (`pkg/msg/Type`), its `.msg` text, and
/// the types its fields use (each once, depth first).
pub trait RosMessage: Serialize {
    const NAME: &'static str;
    const DEFINITION: &'static str;
    /// The nested types' names and definitions.
    fn dependencies() -> Vec<(&'static str, &'static str)>;
}

/// The `ros2msg` schema of `M` (the MCAP well-known schema encodings): its
/// definition, then for each nested type a line of 80 `=`, a line
/// `MSG: pkg/Type` and that type's definition.
pub fn schema<M: RosMessage>() -> String {
    let mut s = M::DEFINITION.to_string();
    for (name, def) in M::dependencies() {
        s.push_str("\n================================================================================\nMSG: ");
        s.push_str(&name.replace("/msg/", "/"));
        s.push('\n');
        s.push_str(def);
    }
    s
}

/// The CDR encapsulation header of little-endian plain CDR (`CDR_LE`,
/// DDS-RTPS 2.3, 10.2 "Serialized payload": representation identifier 0x0001,
/// then two option bytes 0).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `msg` as a rosbag2 payload: [`CDR_LE_HEADER`], then the message in plain
/// little-endian CDR (alignment counted from the byte after the header).
pub fn to_cdr<M: RosMessage>(msg: &M) -> Result<Vec<u8>, cdr_encoding::Error> {
    let body = cdr_encoding::to_vec::<M, LittleEndian>(msg)?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Reads a rosbag2 payload back: the header must be `CDR_LE` (the only one
/// written here) or `CDR_BE` (0x0000); the message follows in that order.
pub fn from_cdr<M: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<M, String> {
    match bytes.get(..2) {
        Some([0x00, 0x01]) => cdr_encoding::from_bytes::<M, LittleEndian>(&bytes[4..]).map(|(m, _)| m).map_err(|e| e.to_string()),
        Some([0x00, 0x00]) => cdr_encoding::from_bytes::<M, byteorder::BigEndian>(&bytes[4..]).map(|(m, _)| m).map_err(|e| e.to_string()),
        _ => Err(format!("not a plain CDR payload (header {:02x?})", &bytes[..bytes.len().min(4)])),
    }
}

/// Serializes a `uint8[]` as one byte string (count, then the bytes): the
/// same CDR as a sequence of octets, written at once.
mod octets {
    pub fn serialize<S: serde::Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        <Vec<u8> as serde::Deserialize>::deserialize(d)
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub const DEFINITION: &'static str = "int32 sec\nuint32 nanosec\n";

    /// The time of `ns` nanoseconds: sec = floor(ns / 1e9), nanosec = the rest
    /// (saturating at the largest `sec`).
    pub fn from_nanos(ns: u64) -> Self {
        Self { sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX), nanosec: (ns % 1_000_000_000) as u32 }
    }

    /// sec * 1e9 + nanosec (0 for a negative time).
    pub fn nanos(&self) -> u64 {
        u64::try_from(self.sec).map_or(0, |s| s * 1_000_000_000 + u64::from(self.nanosec))
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub const DEFINITION: &'static str = "builtin_interfaces/Time stamp\nstring frame_id\n";
    const DEPS: [(&'static str, &'static str); 1] = [("builtin_interfaces/msg/Time", Time::DEFINITION)];

    pub fn new(stamp: Time, frame_id: &str) -> Self {
        Self { stamp, frame_id: frame_id.to_string() }
    }
}

fn header_deps() -> Vec<(&'static str, &'static str)> {
    let mut v = vec![("std_msgs/msg/Header", Header::DEFINITION)];
    v.extend(Header::DEPS);
    v
}

/// `sensor_msgs/msg/Image`: `encoding` is `mono8`, `mono16` or `rgb8`
/// here; `step` is the row length in bytes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "octets")]
    pub data: Vec<u8>,
}

impl RosMessage for Image {
    const NAME: &'static str = "sensor_msgs/msg/Image";
    const DEFINITION: &'static str =
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n";
    fn dependencies() -> Vec<(&'static str, &'static str)> {
        header_deps()
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

impl RegionOfInterest {
    pub const DEFINITION: &'static str = "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";
}

/// `sensor_msgs/msg/CameraInfo`: K = [fx 0 cx; 0 fy cy; 0 0 1], P = [K | 0]
/// for a monocular camera, R = I, `d` the `plumb_bob` coefficients (k1 k2
/// p1 p2 k3).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

impl RosMessage for CameraInfo {
    const NAME: &'static str = "sensor_msgs/msg/CameraInfo";
    const DEFINITION: &'static str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n";
    fn dependencies() -> Vec<(&'static str, &'static str)> {
        let mut v = header_deps();
        v.push(("sensor_msgs/msg/RegionOfInterest", RegionOfInterest::DEFINITION));
        v
    }
}

/// `sensor_msgs/msg/JointState`: names, positions (rad), velocities
/// (rad/s) and efforts, index by index (an empty array: not known).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl RosMessage for JointState {
    const NAME: &'static str = "sensor_msgs/msg/JointState";
    const DEFINITION: &'static str = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n";
    fn dependencies() -> Vec<(&'static str, &'static str)> {
        header_deps()
    }
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    pub const DEFINITION: &'static str = "float64 x\nfloat64 y\nfloat64 z\n";
}

/// `geometry_msgs/msg/Quaternion` (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const DEFINITION: &'static str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
}

/// `geometry_msgs/msg/Transform`: the child frame's pose in the parent's,
/// p_parent = R p_child + t.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl Transform {
    pub const DEFINITION: &'static str = "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n";

    /// The transform of an isometry (translation t, unit quaternion q).
    pub fn of(p: &nalgebra::Isometry3<f64>) -> Self {
        let (t, q) = (p.translation.vector, p.rotation);
        Self { translation: Vector3 { x: t.x, y: t.y, z: t.z }, rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w } }
    }
}

/// `geometry_msgs/msg/TransformStamped`: `header.frame_id` is the parent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

impl TransformStamped {
    pub const DEFINITION: &'static str = "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n";
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const NAME: &'static str = "tf2_msgs/msg/TFMessage";
    const DEFINITION: &'static str = "geometry_msgs/TransformStamped[] transforms\n";
    fn dependencies() -> Vec<(&'static str, &'static str)> {
        let mut v = vec![("geometry_msgs/msg/TransformStamped", TransformStamped::DEFINITION)];
        v.extend(header_deps());
        v.extend([
            ("geometry_msgs/msg/Transform", Transform::DEFINITION),
            ("geometry_msgs/msg/Vector3", Vector3::DEFINITION),
            ("geometry_msgs/msg/Quaternion", Quaternion::DEFINITION),
        ]);
        v
    }
}

/// `geometry_msgs/msg/Twist`: linear (m/s) and angular (rad/s) velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl Twist {
    pub const DEFINITION: &'static str = "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n";

    /// The twist u = (v, w) = (vx, vy, vz, wx, wy, wz).
    pub fn of(u: &[f64; 6]) -> Self {
        Self { linear: Vector3 { x: u[0], y: u[1], z: u[2] }, angular: Vector3 { x: u[3], y: u[4], z: u[5] } }
    }
}

/// `geometry_msgs/msg/TwistStamped`: the twist in `header.frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

impl RosMessage for TwistStamped {
    const NAME: &'static str = "geometry_msgs/msg/TwistStamped";
    const DEFINITION: &'static str = "std_msgs/Header header\ngeometry_msgs/Twist twist\n";
    fn dependencies() -> Vec<(&'static str, &'static str)> {
        let mut v = header_deps();
        v.extend([("geometry_msgs/msg/Twist", Twist::DEFINITION), ("geometry_msgs/msg/Vector3", Vector3::DEFINITION)]);
        v
    }
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

impl MultiArrayDimension {
    pub const DEFINITION: &'static str = "string label\nuint32 size\nuint32 stride\n";
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    pub dim: Vec<MultiArrayDimension>,
    pub data_offset: u32,
}

impl MultiArrayLayout {
    pub const DEFINITION: &'static str = "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n";
}

/// `std_msgs/msg/Float64MultiArray`: what a `forward_command_controller`
/// (ros2_controllers' velocity controller) takes, one value per joint in
/// its `joints` order, with an empty layout; the servo's numbers carry a
/// labelled layout.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    pub layout: MultiArrayLayout,
    pub data: Vec<f64>,
}

impl Float64MultiArray {
    /// A one-dimensional array: dim = [{label, size = n, stride = n}].
    pub fn labelled(label: &str, data: Vec<f64>) -> Self {
        let n = data.len() as u32;
        Self {
            layout: MultiArrayLayout { dim: vec![MultiArrayDimension { label: label.to_string(), size: n, stride: n }], data_offset: 0 },
            data,
        }
    }
}

impl RosMessage for Float64MultiArray {
    const NAME: &'static str = "std_msgs/msg/Float64MultiArray";
    const DEFINITION: &'static str = "std_msgs/MultiArrayLayout layout\nfloat64[] data\n";
    fn dependencies() -> Vec<(&'static str, &'static str)> {
        vec![
            ("std_msgs/msg/MultiArrayLayout", MultiArrayLayout::DEFINITION),
            ("std_msgs/msg/MultiArrayDimension", MultiArrayDimension::DEFINITION),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Header at t = 1.5 s in frame "camera": sec 1 (i32), nanosec 5e8
    /// (u32), the string's length 7 (6 letters and the NUL), the bytes.
    #[test]
    fn header_is_plain_cdr() {
        let h = Header::new(Time::from_nanos(1_500_000_000), "camera");
        let b = to_cdr(&TwistStamped { header: h, twist: Twist::of(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]) }).unwrap();
        assert_eq!(&b[..4], &CDR_LE_HEADER);
        assert_eq!(&b[4..8], &1i32.to_le_bytes());
        assert_eq!(&b[8..12], &500_000_000u32.to_le_bytes());
        assert_eq!(&b[12..16], &7u32.to_le_bytes());
        assert_eq!(&b[16..23], b"camera\0");
        // The float64s align to 8 from the payload's start: 19 bytes padded to 24.
        assert_eq!(&b[4 + 24..4 + 32], &1.0f64.to_le_bytes());
        assert_eq!(b.len(), 4 + 24 + 48);
    }

    #[test]
    fn image_round_trips_with_its_bytes_at_once() {
        let img = Image {
            header: Header::new(Time { sec: 3, nanosec: 7 }, "camera"),
            height: 2,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![1, 2, 3, 4, 5, 6],
        };
        let b = to_cdr(&img).unwrap();
        // Body: stamp 0..8, "camera" 8..19, sizes 20..28, "mono8" 28..38,
        // is_bigendian 38, step 40..44, the count 44..48, the bytes 48..54.
        assert_eq!(b.len(), 4 + 54);
        assert_eq!(&b[b.len() - 6..], &[1, 2, 3, 4, 5, 6]);
        assert_eq!(&b[b.len() - 10..b.len() - 6], &6u32.to_le_bytes());
        assert_eq!(from_cdr::<Image>(&b).unwrap(), img);
    }

    #[test]
    fn camera_info_arrays_have_no_count() {
        let ci = CameraInfo { header: Header::new(Time::default(), "c"), d: vec![0.0; 5], ..CameraInfo::default() };
        let b = to_cdr(&ci).unwrap();
        // Offsets in the body: stamp 0..8, "c" 8..14, height and width
        // 16..24, "" 24..29, d's count 32..36 and values 40..80 (aligned to 8),
        // k r p 80..320 with no counts, binnings 320..328, roi 328..345.
        assert_eq!(b.len(), 4 + 345);
        assert_eq!(&b[4 + 32..4 + 36], &5u32.to_le_bytes());
        assert_eq!(from_cdr::<CameraInfo>(&b).unwrap(), ci);
    }

    #[test]
    fn schema_lists_each_nested_type_once() {
        let s = schema::<TfMessage>();
        assert!(s.starts_with("geometry_msgs/TransformStamped[] transforms\n"));
        for t in [
            "geometry_msgs/TransformStamped",
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Transform",
            "geometry_msgs/Vector3",
            "geometry_msgs/Quaternion",
        ] {
            assert_eq!(s.matches(&format!("MSG: {t}\n")).count(), 1, "{t} in\n{s}");
        }
        assert!(from_cdr::<Header>(&[1, 2]).is_err());
    }
}
