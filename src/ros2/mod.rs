//! ROS 2: the messages ([`msg`], CDR through serde) and their MCAP and
//! rosbag2 form ([`bag`]), which `run --mcap` and `run --rosbag` write;
//! with feature `ros2`, the servo node and the simulated cell on DDS
//! (`ros2-client` over RustDDS).

pub mod bag;
#[cfg(feature = "ros2")]
pub mod dds;
pub mod msg;
#[cfg(feature = "ros2")]
pub mod node;
