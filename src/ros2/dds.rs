//! The DDS side of the ROS 2 node and the simulated cell (`ros2-client` over
//! RustDDS): the participant, the QoS profiles, topics by ROS 2 name, and
//! images in and out.
//!
//! ROS 2 maps a topic `/a/b` of type `pkg/msg/T` to the DDS topic `rt/a/b`
//! of type `pkg::msg::dds_::T_` (the rmw naming rules, which `ros2-client`
//! applies); the payload is the message in CDR ([`super::msg`]).

use super::msg::{Image, RosMessage};
use moment_servo_vision::frame::{Frame, Pixels};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use std::net::{IpAddr, Ipv4Addr};
use std::time::Instant;

/// Where the participant talks: the ROS domain and the interfaces.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Network {
    /// The ROS domain ID (`ROS_DOMAIN_ID`): DDS ports 7400 + 250 d + ...
    pub domain_id: u16,
    /// The interfaces' addresses the participant may use; empty: every one
    /// (RustDDS's default). `[127.0.0.1]` keeps it on loopback: discovery by
    /// unicast to the local ports, no multicast sent.
    pub only: Vec<IpAddr>,
}

impl Network {
    /// Domain `domain_id` on loopback only.
    pub fn loopback(domain_id: u16) -> Self {
        Self { domain_id, only: vec![IpAddr::V4(Ipv4Addr::LOCALHOST)] }
    }
}

/// Errors of the DDS side.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    #[error("creating the DDS participant on domain {domain}: {reason}")]
    Participant { domain: u16, reason: String },
    #[error("`{name}` is not a ROS 2 name: {reason}")]
    Name { name: String, reason: String },
    #[error("creating {what} {topic}: {reason}")]
    Create { what: &'static str, topic: String, reason: String },
}

/// A ROS 2 node on its own participant, restricted to `net`.
pub fn node(name: &str, net: &Network) -> Result<Node, DdsError> {
    let mut b = DomainParticipantBuilder::new(net.domain_id);
    if !net.only.is_empty() {
        b = b.with_only_networks(net.only.clone());
    }
    let dp = b.build().map_err(|e| DdsError::Participant { domain: net.domain_id, reason: e.to_string() })?;
    let ctx = Context::from_domain_participant(dp).map_err(|e| DdsError::Participant { domain: net.domain_id, reason: e.to_string() })?;
    let n = NodeName::new("/", name).map_err(|e| DdsError::Name { name: name.into(), reason: format!("{e:?}") })?;
    ctx.new_node(n, NodeOptions::new().enable_rosout(false))
        .map_err(|e| DdsError::Participant { domain: net.domain_id, reason: format!("the node {name}: {e:?}") })
}

/// ROS 2's sensor-data profile (`rmw_qos_profile_sensor_data`): best effort,
/// volatile, keep last 5: what camera drivers publish images with.
pub fn sensor_data() -> QosProfile {
    QosProfile::subscription_default().history(ros2_client::qos::History::KeepLast { depth: 5 })
}

/// ROS 2's default profile (`rmw_qos_profile_default`): reliable, volatile,
/// keep last 10: what controllers and MoveIt Servo take commands with, and
/// what `/joint_states` and `/tf` are published with.
pub fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(ros2_client::qos::WhenFull::DEFAULT)
        .history(ros2_client::qos::History::KeepLast { depth: 10 })
}

/// The QoS an image topic is published and read with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageQos {
    /// [`sensor_data`]: what camera drivers use; a frame with a lost fragment is lost.
    SensorData,
    /// [`reliable`]: every fragment repaired, at the cost of latency.
    Reliable,
}

impl ImageQos {
    pub fn profile(self) -> QosProfile {
        match self {
            ImageQos::SensorData => sensor_data(),
            ImageQos::Reliable => reliable(),
        }
    }
}

fn topic_of<M: RosMessage>(node: &mut Node, topic: &str, qos: &QosProfile) -> Result<ros2_client::dds::rustdds::Topic, DdsError> {
    let (ns, base) = match topic.rfind('/') {
        Some(0) | None => ("/", topic.trim_start_matches('/')),
        Some(k) => (&topic[..k], &topic[k + 1..]),
    };
    let name = Name::new(ns, base).map_err(|e| DdsError::Name { name: topic.into(), reason: format!("{e:?}") })?;
    let mut parts = M::NAME.split("/msg/");
    let (pkg, ty) = (parts.next().unwrap_or_default(), parts.next().unwrap_or_default());
    node.create_topic(&name, MessageTypeName::new(pkg, ty), qos).map_err(|e| DdsError::Create {
        what: "the topic",
        topic: topic.into(),
        reason: format!("{e:?}"),
    })
}

/// A publisher of `M` on `topic` with `qos`.
pub fn publisher<M: RosMessage>(node: &mut Node, topic: &str, qos: QosProfile) -> Result<Publisher<M>, DdsError> {
    let t = topic_of::<M>(node, topic, &qos)?;
    node.create_publisher::<M>(&t, Some(qos)).map_err(|e| DdsError::Create {
        what: "a publisher on",
        topic: topic.into(),
        reason: format!("{e:?}"),
    })
}

/// A subscription to `M` on `topic` with `qos`.
pub fn subscription<M: RosMessage + for<'de> serde::Deserialize<'de> + 'static>(
    node: &mut Node,
    topic: &str,
    qos: QosProfile,
) -> Result<Subscription<M>, DdsError> {
    let t = topic_of::<M>(node, topic, &qos)?;
    node.create_subscription::<M>(&t, Some(qos)).map_err(|e| DdsError::Create {
        what: "a subscription to",
        topic: topic.into(),
        reason: format!("{e:?}"),
    })
}

/// An `Image` message as a frame, dated `received`: `mono8` / `8UC1` as
/// Mono8, `mono16` / `16UC1` as Mono16 of 16 significant bits (either byte
/// order, `is_bigendian`), rows read `step` bytes apart (step >= width x
/// bytes per pixel, the data at least step x height bytes).
pub fn frame_of(img: &Image, sequence: u64, received: Instant) -> Result<Frame, String> {
    let (w, h) = (img.width as usize, img.height as usize);
    let bpp = match img.encoding.as_str() {
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        e => return Err(format!("image encoding `{e}`: the node reads mono8 and mono16")),
    };
    let step = img.step as usize;
    if w == 0 || h == 0 || step < w * bpp || img.data.len() < step * (h - 1) + w * bpp {
        return Err(format!("a {w} x {h} {} image with step {step} and {} bytes", img.encoding, img.data.len()));
    }
    let rows = (0..h).map(|y| &img.data[y * step..y * step + w * bpp]);
    let (pixels, bits) = if bpp == 1 {
        (Pixels::Mono8(rows.flatten().copied().collect()), 8)
    } else {
        let px = rows
            .flat_map(|r| r.chunks_exact(2))
            .map(|b| if img.is_bigendian != 0 { u16::from_be_bytes([b[0], b[1]]) } else { u16::from_le_bytes([b[0], b[1]]) })
            .collect();
        (Pixels::Mono16(px), 16)
    };
    Frame::new(img.width, img.height, pixels, bits, received, sequence).map_err(|e| e.to_string())
}

/// A frame as an `Image` message: Mono8 as `mono8`, Mono16 as `mono16`
/// little-endian, the window's pixels placed in a full sensor image.
pub fn image_of(f: &Frame, header: super::msg::Header) -> Image {
    let (w, h) = (f.width as usize, f.height as usize);
    let (x0, y0, ww) = (f.x0 as usize, f.y0 as usize, f.w as usize);
    let (encoding, bpp) = match &f.pixels {
        Pixels::Mono8(_) => ("mono8", 1),
        Pixels::Mono16(_) => ("mono16", 2),
    };
    let mut data = vec![0u8; w * h * bpp];
    let put = |data: &mut Vec<u8>, k: usize, bytes: &[u8]| {
        let (x, y) = (x0 + k % ww.max(1), y0 + k / ww.max(1));
        let at = (y * w + x) * bpp;
        data[at..at + bpp].copy_from_slice(bytes);
    };
    match &f.pixels {
        Pixels::Mono8(p) => p.iter().enumerate().for_each(|(k, v)| put(&mut data, k, &[*v])),
        Pixels::Mono16(p) => p.iter().enumerate().for_each(|(k, v)| put(&mut data, k, &v.to_le_bytes())),
    }
    Image { header, height: f.height, width: f.width, encoding: encoding.into(), is_bigendian: 0, step: (w * bpp) as u32, data }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msg::Header;

    #[test]
    fn mono16_frames_round_trip_and_padded_rows_are_read_by_step() {
        let f = Frame::new(3, 2, Pixels::Mono16(vec![1, 2, 3, 256, 512, 65535]), 16, Instant::now(), 4).unwrap();
        let img = image_of(&f, Header::default());
        assert_eq!((img.encoding.as_str(), img.step, img.data.len()), ("mono16", 6, 12));
        let back = frame_of(&img, 4, Instant::now()).unwrap();
        assert_eq!(back.pixels, f.pixels);
        // Mono8 with rows padded to 4 bytes.
        let padded =
            Image { width: 3, height: 2, step: 4, encoding: "mono8".into(), data: vec![1, 2, 3, 0, 4, 5, 6, 0], ..Image::default() };
        assert_eq!(frame_of(&padded, 0, Instant::now()).unwrap().pixels, Pixels::Mono8(vec![1, 2, 3, 4, 5, 6]));
        let short = Image { data: vec![0; 5], ..padded.clone() };
        assert!(frame_of(&short, 0, Instant::now()).is_err());
        let rgb = Image { encoding: "rgb8".into(), ..padded };
        assert!(frame_of(&rgb, 0, Instant::now()).unwrap_err().contains("rgb8"));
    }
}
