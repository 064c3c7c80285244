//! The ROS 2 graph as data: topic names, the messages of the core's values
//! (built once, for the DDS nodes and the in-process recorder alike), and
//! episodes recorded to MCAP in the rosbag2 layout.
#![warn(missing_docs, unreachable_pub)]

pub mod bag;
pub mod bag_scan;
pub mod messages;
pub mod recorder;
