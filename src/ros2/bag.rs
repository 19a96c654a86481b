//! ROS 2 messages into MCAP, alone (`--mcap FILE`) or as a rosbag2 folder
//! (`--rosbag DIR`: `metadata.yaml` beside `DIR_0.mcap`), as rosbag2's MCAP
//! storage plugin writes them: profile `ros2`, each topic a channel of
//! message encoding `cdr` whose schema is the type's `ros2msg` text
//! ([`msg::schema`]), each message the CDR payload with its encapsulation
//! header ([`msg::to_cdr`]), LZ4-compressed chunks. `ros2 bag play DIR`,
//! rosbags, Foxglove and Rerun read them.

use super::msg::{self, RosMessage};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Errors of writing a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("cannot create {path}: {source}")]
    Create { path: String, source: std::io::Error },
    #[error("{0} exists and is not empty (a rosbag2 folder is written new)")]
    NotEmpty(String),
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("encoding {topic} as CDR: {source}")]
    Cdr { topic: String, source: cdr_encoding::Error },
    #[error("topic {topic} carries {have}, not {want}")]
    Type { topic: String, have: &'static str, want: &'static str },
}

/// One topic: its channel, type and count.
struct Topic {
    channel: u16,
    type_name: &'static str,
    count: u64,
}

/// What a finished bag holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagStats {
    /// The MCAP file.
    pub path: PathBuf,
    pub messages: u64,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
}

/// An MCAP file of ROS 2 messages being written.
pub struct BagWriter {
    w: mcap::Writer<BufWriter<File>>,
    topics: BTreeMap<String, Topic>,
    schemas: BTreeMap<&'static str, u16>,
    /// The rosbag2 folder, when the file is one's storage.
    folder: Option<PathBuf>,
    path: PathBuf,
    /// First and last log time, ns.
    span: Option<(u64, u64)>,
    messages: u64,
}

impl BagWriter {
    /// A bare MCAP file at `path`.
    pub fn create_mcap(path: &Path) -> Result<Self, BagError> {
        Self::open(path.to_path_buf(), None)
    }

    /// A rosbag2 folder at `dir` (created, or empty): its storage is
    /// `dir/NAME_0.mcap` with NAME the folder's name, as `ros2 bag record`
    /// names it; [`BagWriter::finish`] writes `metadata.yaml`.
    pub fn create_rosbag(dir: &Path) -> Result<Self, BagError> {
        let create = |source| BagError::Create { path: dir.display().to_string(), source };
        if dir.exists() && std::fs::read_dir(dir).map_err(create)?.next().is_some() {
            return Err(BagError::NotEmpty(dir.display().to_string()));
        }
        std::fs::create_dir_all(dir).map_err(create)?;
        let name = dir.file_name().map_or_else(|| "rosbag2".to_string(), |n| n.to_string_lossy().into_owned());
        Self::open(dir.join(format!("{name}_0.mcap")), Some(dir.to_path_buf()))
    }

    fn open(path: PathBuf, folder: Option<PathBuf>) -> Result<Self, BagError> {
        let file = File::create(&path).map_err(|source| BagError::Create { path: path.display().to_string(), source })?;
        let w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("ros2")
            .library(concat!("moment-servo ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))?;
        Ok(Self { w, topics: BTreeMap::new(), schemas: BTreeMap::new(), folder, path, span: None, messages: 0 })
    }

    /// Writes `msg` on `topic` at log time = publish time = `t_ns`; the
    /// topic's channel (and its type's schema) is added at its first
    /// message, and every later message on it must be of the same type.
    pub fn write<M: RosMessage>(&mut self, topic: &str, t_ns: u64, msg: &M) -> Result<(), BagError> {
        let data = msg::to_cdr(msg).map_err(|source| BagError::Cdr { topic: topic.to_string(), source })?;
        self.write_cdr::<M>(topic, t_ns, &data)
    }

    /// Writes a payload already in CDR (what went on the wire) as a message of type `M`.
    pub fn write_cdr<M: RosMessage>(&mut self, topic: &str, t_ns: u64, data: &[u8]) -> Result<(), BagError> {
        if !self.topics.contains_key(topic) {
            let schema = match self.schemas.get(M::NAME) {
                Some(&id) => id,
                None => {
                    let id = self.w.add_schema(M::NAME, "ros2msg", msg::schema::<M>().as_bytes())?;
                    self.schemas.insert(M::NAME, id);
                    id
                }
            };
            let channel = self.w.add_channel(schema, topic, "cdr", &BTreeMap::new())?;
            self.topics.insert(topic.to_string(), Topic { channel, type_name: M::NAME, count: 0 });
        }
        let t = self.topics.get_mut(topic).expect("added above");
        if t.type_name != M::NAME {
            return Err(BagError::Type { topic: topic.to_string(), have: t.type_name, want: M::NAME });
        }
        let header = mcap::records::MessageHeader { channel_id: t.channel, sequence: t.count as u32, log_time: t_ns, publish_time: t_ns };
        self.w.write_to_known_channel(&header, data)?;
        t.count += 1;
        self.messages += 1;
        self.span = Some(self.span.map_or((t_ns, t_ns), |(a, b)| (a.min(t_ns), b.max(t_ns))));
        Ok(())
    }

    /// Closes the MCAP (summary and index) and, for a rosbag2 folder,
    /// writes its `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagStats, BagError> {
        self.w.finish()?;
        let topics: BTreeMap<String, u64> = self.topics.iter().map(|(k, t)| (k.clone(), t.count)).collect();
        if let Some(dir) = &self.folder {
            let file = self.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let types: Vec<(&str, &str, u64)> = self.topics.iter().map(|(k, t)| (k.as_str(), t.type_name, t.count)).collect();
            let yaml = metadata_yaml(&file, self.span, self.messages, &types);
            let path = dir.join("metadata.yaml");
            std::fs::write(&path, yaml).map_err(|source| BagError::Create { path: path.display().to_string(), source })?;
        }
        Ok(BagStats { path: self.path, messages: self.messages, topics })
    }
}

/// `metadata.yaml` of a rosbag2 folder, version 5 (ROS 2 Humble's
/// `rosbag2_storage::BagMetadata`): the storage `mcap`, the span from the
/// first to the last message (`starting_time`, `duration`, ns), the count,
/// each topic with its type, serialization format `cdr`, no recorded QoS
/// (`ros2 bag play` then offers its defaults) and its count, no compression
/// beyond the MCAP's own chunks, and the one storage file.
pub fn metadata_yaml(file: &str, span: Option<(u64, u64)>, messages: u64, topics: &[(&str, &str, u64)]) -> String {
    let (start, end) = span.unwrap_or((0, 0));
    let duration = end - start;
    let mut y = String::from("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n");
    y += &format!("  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n");
    y += &format!("  message_count: {messages}\n  topics_with_message_count:\n");
    for (name, ty, count) in topics {
        y += &format!(
            "    - topic_metadata:\n        name: {name}\n        type: {ty}\n        serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: {count}\n"
        );
    }
    y += "  compression_format: \"\"\n  compression_mode: \"\"\n";
    y += &format!("  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n");
    y += &format!("      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n");
    y += &format!("      message_count: {messages}\n");
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msg::{Float64MultiArray, Header, Time, TwistStamped};

    #[test]
    fn a_rosbag_folder_has_its_metadata_and_refuses_a_full_folder() {
        let dir = std::env::temp_dir().join(format!("ms-bag-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut b = BagWriter::create_rosbag(&dir).unwrap();
        b.write("/a", 10, &Float64MultiArray::labelled("x", vec![1.0])).unwrap();
        b.write("/a", 30, &Float64MultiArray::labelled("x", vec![2.0])).unwrap();
        let ts = TwistStamped { header: Header::new(Time::from_nanos(20), "camera"), ..TwistStamped::default() };
        b.write("/b", 20, &ts).unwrap();
        assert!(matches!(b.write("/b", 40, &Float64MultiArray::default()), Err(BagError::Type { .. })));
        let stats = b.finish().unwrap();
        assert_eq!(stats.messages, 3);
        assert_eq!(stats.topics["/a"], 2);
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(stats.path, dir.join(format!("{name}_0.mcap")));
        let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(yaml.contains("duration:\n    nanoseconds: 20\n  starting_time:\n    nanoseconds_since_epoch: 10\n"), "{yaml}");
        assert!(yaml.contains("name: /b\n        type: geometry_msgs/msg/TwistStamped\n"), "{yaml}");
        assert!(matches!(BagWriter::create_rosbag(&dir), Err(BagError::NotEmpty(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
