//! The DDS glue of perpetua: ROS 2 conventions (`--ros-args`, typed
//! parameters and their services, names and remapping, ROS_DOMAIN_ID and
//! the discovery range, sim time from a correctly typed `/clock` reader,
//! QoS, /rosout) and the three node programs, `physics`, `action_server`
//! and `uav_controller`, each a thin wrapper of the pure core. All of
//! ros2-client's generics are instantiated here, once, so that the node
//! binaries stay thin.
#![warn(missing_docs, unreachable_pub)]

pub mod action_server_node;
pub mod bag_nodes;
pub mod bench;
pub mod checkpoint;
pub mod controller_node;
pub mod graph;
pub mod hop_trace;
pub mod observer;
pub mod physics_node;
pub mod ros_args;
pub mod runtime;
pub mod wait;

use anyhow::anyhow;
use perpetua_engine::Config;
use ros2_client::{ParameterValue, ServiceMapping};

use crate::runtime::{ParamSpec, RosNode};

/// The node programs, by name.
pub const NODES: [&str; 3] = ["physics", "action_server", "uav_controller"];

/// Runs the node program `name` with its arguments (everything after the
/// program name: `--ros-args ...`).
pub fn run_node(name: &str, args: Vec<String>) -> anyhow::Result<()> {
    match name {
        "physics" => physics_node::run(args),
        "action_server" => action_server_node::run(args),
        "uav_controller" => controller_node::run(args),
        other => Err(anyhow!("unknown node '{other}'; the nodes are {}", NODES.join(", "))),
    }
}

/// The parameters every node has: the world file and overrides.
pub fn config_params() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new(
            "world_file",
            ParameterValue::String(String::new()),
            "world/experiment TOML; empty: the thesis's",
        ),
        ParamSpec::new(
            "set",
            ParameterValue::StringArray(vec![]),
            "configuration overrides key=value, as perpetua --set",
        ),
    ]
}

/// The configuration a node's `world_file` and `set` parameters give.
pub fn load_config(ros: &RosNode) -> anyhow::Result<Config> {
    let file = ros.string("world_file");
    let path = (!file.is_empty()).then(|| std::path::PathBuf::from(&file));
    Config::load(path.as_deref(), &ros.strings("set")).map_err(|e| anyhow!("invalid configuration: {e}"))
}

/// The words of the `service_mapping` parameter.
pub const SERVICE_MAPPINGS: &[&str] = &["enhanced", "cyclone"];

/// The most UAVs a node's `uavs` parameter takes.
pub const MAX_UAVS: i64 = 64;

/// The service mapping a parameter names.
pub fn service_mapping(name: &str) -> anyhow::Result<ServiceMapping> {
    match name {
        "enhanced" => Ok(ServiceMapping::Enhanced),
        "cyclone" => Ok(ServiceMapping::Cyclone),
        other => Err(anyhow!(
            "service_mapping '{other}' is not one of enhanced (Fast DDS, Jazzy's default), cyclone"
        )),
    }
}
