//! The graph's names and QoS (SPEC section 6), and conversions between
//! the core's values and the messages.
//!
//! | topic | QoS | why |
//! |---|---|---|
//! | `clock` | reliable, volatile, keep last 10 | a stream; a late reader needs only the next tick |
//! | `uav_N/pose` | reliable, volatile, keep last 10 | a stream at the tick rate |
//! | `uav_N/setpoint` | reliable, transient-local, keep last 1 | a late physics still gets the current command |
//! | `uav_N` (state) | reliable, transient-local, keep last 1 | a late subscriber gets the current state |
//! | `uavN_reward_collected` | reliable, transient-local, keep last 1000 | every pop of an episode, for a late subscriber too |
//! | `bubbles` | reliable, transient-local, keep last 1 | the registry now |
//! | `markers` | reliable, transient-local, keep last 1 | the scene now |
//! | `uav_N/telemetry` | reliable, transient-local, keep last 1000 | every decision of an episode |

use nalgebra::Point3;
use perpetua_msgs::builtin_interfaces::msg::Time;
use perpetua_msgs::geometry_msgs::msg::Point;
use perpetua_msgs::perpetua_msgs::msg::UavState as UavStateMsg;
use perpetua_msgs::std_msgs::msg::Header;
use perpetua_world::{Cell, Direction, Grid, TimeReward, UavState};
use ros2_client::qos::{Durability, History};
use ros2_client::QosProfile;

/// The frame every position is in.
pub const WORLD_FRAME: &str = "map";

/// Reliable, volatile, keep last `depth`.
pub fn stream_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default().durability(Durability::Volatile).history(History::KeepLast { depth })
}

/// Reliable, transient-local, keep last `depth`.
pub fn latched_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
}

/// Depth of the event topics: every event of a 5-minute episode.
pub const EVENT_DEPTH: usize = 1000;

/// `uav_N`
pub fn state_topic(uav: usize) -> String {
    format!("uav_{uav}")
}

/// `uavN_reward_collected` (the thesis's names).
pub fn reward_topic(uav: usize) -> String {
    format!("uav{uav}_reward_collected")
}

/// `uav_N/<leaf>`
pub fn uav_topic(uav: usize, leaf: &str) -> String {
    format!("uav_{uav}/{leaf}")
}

/// Simulated seconds as a ROS time.
pub fn time(t: f64) -> Time {
    let nanos = (t * 1e9).round() as i64;
    Time { sec: nanos.div_euclid(1_000_000_000) as i32, nanosec: nanos.rem_euclid(1_000_000_000) as u32 }
}

/// A ROS time as simulated seconds.
pub fn seconds(t: &Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

/// A header at simulated time `t` in the world frame.
pub fn header(t: f64) -> Header {
    Header { stamp: time(t), frame_id: WORLD_FRAME.into() }
}

/// A point message.
pub fn point(p: &Point3<f64>) -> Point {
    Point { x: p.x, y: p.y, z: p.z }
}

/// A point of a message.
pub fn point3(p: &Point) -> Point3<f64> {
    Point3::new(p.x, p.y, p.z)
}

/// The state message of a UAV.
#[allow(clippy::too_many_arguments)]
pub fn state_message(
    grid: &Grid,
    uav: usize,
    t: f64,
    position: &Point3<f64>,
    state: &UavState,
    index: u64,
    target: Option<Cell>,
) -> UavStateMsg {
    UavStateMsg {
        header: header(t),
        uav_id: uav as u32,
        position: point(position),
        waypoint: point(&grid.position(state.waypoint)),
        time_rewards: state.time_rewards.iter().map(|t| t.value()).collect(),
        direction: state.direction.value(),
        state_index: index,
        moving: target.is_some(),
        target: target.map(|c| point(&grid.position(c))).unwrap_or_default(),
        collisions: 0,
    }
}

/// The core state of a state message, or why it is malformed.
pub fn state_of_message(grid: &Grid, bubbles: usize, m: &UavStateMsg) -> Result<UavState, String> {
    let waypoint = grid
        .cell_at(&point3(&m.waypoint))
        .ok_or_else(|| format!("way-point {:?} is not on the grid", m.waypoint))?;
    if m.time_rewards.len() != bubbles {
        return Err(format!("{} time_rewards for {bubbles} bubbles", m.time_rewards.len()));
    }
    let time_rewards = m
        .time_rewards
        .iter()
        .map(|&v| TimeReward::from_value(v).ok_or_else(|| format!("time_reward {v} is not 0, 2 or 3")))
        .collect::<Result<_, _>>()?;
    let direction =
        Direction::from_value(m.direction).ok_or_else(|| format!("direction {} is not 0-4", m.direction))?;
    Ok(UavState { waypoint, time_rewards, direction })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_convert_both_ways() {
        for t in [0.0, 0.02, 1.5, 299.98, 300.0] {
            assert!((seconds(&time(t)) - t).abs() < 1e-9);
        }
        assert_eq!(time(1.25), Time { sec: 1, nanosec: 250_000_000 });
    }

    #[test]
    fn names_resolve_into_the_namespace_and_remap() {
        let n = crate::runtime::Names::new("/team", &[("uav_0".into(), "/robot/state".into())]);
        assert_eq!(n.resolve("uav_0"), "/robot/state");
        assert_eq!(n.resolve("uav_1"), "/team/uav_1");
        assert_eq!(n.resolve("/clock"), "/clock");
        let root = crate::runtime::Names::new("/", &[]);
        assert_eq!(root.resolve("uav_0/pose"), "/uav_0/pose");
    }

    #[test]
    fn state_messages_round_trip_and_malformed_ones_are_refused() {
        let grid = Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 };
        let s = UavState {
            waypoint: Cell::new(1, 0, 1),
            time_rewards: vec![
                TimeReward::Available,
                TimeReward::RecentlyPopped,
                TimeReward::PoppedAWhileAgo,
            ],
            direction: Direction::NegativeY,
        };
        let m = state_message(&grid, 1, 2.5, &Point3::new(-1.0, 0.02, 3.0), &s, 7, Some(Cell::new(0, 0, 1)));
        assert_eq!(state_of_message(&grid, 3, &m).unwrap(), s);
        assert!(m.moving);
        let mut bad = m.clone();
        bad.time_rewards[0] = 1;
        assert!(state_of_message(&grid, 3, &bad).unwrap_err().contains("not 0, 2 or 3"));
        let mut bad = m;
        bad.waypoint.x = -1.5;
        assert!(state_of_message(&grid, 3, &bad).unwrap_err().contains("not on the grid"));
    }
}
