//! The graph's QoS (docs/graph.md), as ros2-client profiles; the names
//! and messages are perpetua-graph's.
//!
//! | topic | QoS | why |
//! |---|---|---|
//! | `clock` | reliable, volatile, keep last 10 | a stream; a late reader needs only the next tick (the controllers read it best effort, keep last 1: [`clock_reader_qos`]) |
//! | `uav_N/pose` | reliable, volatile, keep last 10 | a stream at the tick rate |
//! | `uav_N/setpoint` | reliable, transient-local, keep last 1 | a late physics still gets the current command |
//! | `uav_N` (state) | reliable, transient-local, keep last 1 | a late subscriber gets the current state |
//! | `uavN_reward_collected` | reliable, transient-local, keep last 1000 | every pop of an episode, for a late subscriber too |
//! | `bubbles` | reliable, transient-local, keep last 1 | the registry now |
//! | `markers` | reliable, transient-local, keep last 1 | the scene now |
//! | `uav_N/telemetry` | reliable, transient-local, keep last 1000 | every decision of an episode |

pub use perpetua_graph::messages::*;
use ros2_client::qos::{Durability, History};
use ros2_client::QosProfile;

/// Reliable, volatile, keep last `depth`.
pub fn stream_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default().durability(Durability::Volatile).history(History::KeepLast { depth })
}

/// A reader of `/clock` that only needs the time now: best effort, keep
/// last 1, as rclcpp's `ClockQoS` (its `TimeSource`) reads it. It matches
/// the physics' reliable writer and sends it no acknowledgements: at a
/// real-time factor of 100 the clock ticks 5,000 times a second.
pub fn clock_reader_qos() -> QosProfile {
    QosProfile::subscription_default()
}

/// Reliable, transient-local, keep last `depth`.
pub fn latched_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
}

/// A goal id as the protocols keep it (the UUID's bytes).
pub fn goal_id(id: ros2_client::action::GoalId) -> perpetua_world::GoalId {
    *id.uuid.as_bytes()
}

/// A protocol's goal id as ROS 2's action protocol carries it.
pub fn ros_goal_id(id: perpetua_world::GoalId) -> ros2_client::action::GoalId {
    ros2_client::action::GoalId { uuid: uuid::Uuid::from_bytes(id) }
}

#[cfg(test)]
mod tests {
    #[test]
    fn names_resolve_into_the_namespace_and_remap() {
        let n = crate::runtime::Names::new("/team", &[("uav_0".into(), "/robot/state".into())]);
        assert_eq!(n.resolve("uav_0"), "/robot/state");
        assert_eq!(n.resolve("uav_1"), "/team/uav_1");
        assert_eq!(n.resolve("/clock"), "/clock");
        let root = crate::runtime::Names::new("/", &[]);
        assert_eq!(root.resolve("uav_0/pose"), "/uav_0/pose");
    }
}
