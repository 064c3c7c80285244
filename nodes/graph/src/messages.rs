//! The graph's names and the messages of the core's values: what the
//! nodes publish over DDS and what the in-process recorder writes to bags
//! is built here, once.

use nalgebra::Point3;
use perpetua_msgs::builtin_interfaces::msg::Time;
use perpetua_msgs::geometry_msgs::msg::Point;
use perpetua_msgs::geometry_msgs::msg::{Pose, PoseStamped, Quaternion, Vector3};
use perpetua_msgs::perpetua_msgs::msg::UavState as UavStateMsg;
use perpetua_msgs::perpetua_msgs::msg::{Bubble, Bubbles, LearningTelemetry, RewardCollected};
use perpetua_msgs::std_msgs::msg::ColorRGBA;
use perpetua_msgs::std_msgs::msg::Header;
use perpetua_msgs::visualization_msgs::msg::{Marker, MarkerArray};
use perpetua_world::{ActionServerProtocol, Cell, Direction, Grid, Pop, TimeReward, UavState, World};

/// The frame every position is in.
pub const WORLD_FRAME: &str = "map";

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

/// The scene for RViz and Foxglove: a sphere per UAV and per bubble (faint when popped).
pub fn markers(world: &World, positions: &[Point3<f64>], t: f64) -> MarkerArray {
    let sphere = |ns: &str, id: i32, p: &Point3<f64>, d: f64, color: ColorRGBA| Marker {
        header: header(t),
        ns: ns.into(),
        id,
        r#type: Marker::SPHERE,
        action: Marker::ADD,
        pose: Pose { position: point(p), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } },
        scale: Vector3 { x: d, y: d, z: d },
        color,
        frame_locked: false,
        ..Default::default()
    };
    let mut markers: Vec<Marker> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| sphere("uavs", i as i32, p, 0.25, ColorRGBA { r: 0.1, g: 0.3, b: 0.9, a: 1.0 }))
        .collect();
    for (i, b) in world.bubbles().iter().enumerate() {
        let alpha = if b.available { 0.6 } else { 0.08 };
        markers.push(sphere(
            "bubbles",
            i as i32,
            &b.position,
            0.4,
            ColorRGBA { r: 0.95, g: 0.6, b: 0.1, a: alpha },
        ));
    }
    MarkerArray { markers }
}

/// The reward message of a pop; `total`: the UAV's pops so far, this one included.
pub fn reward_message(server: &ActionServerProtocol, pop: &Pop, total: u32, t: f64) -> RewardCollected {
    let b = &server.core().world().bubbles()[pop.bubble];
    RewardCollected {
        header: header(t),
        uav_id: pop.uav as u32,
        bubble_name: b.name.clone(),
        bubble_position: point(&b.position),
        reward: 1,
        total,
    }
}

/// UAV `uav`'s state message as the action server last published it: its
/// 7-field state, move and collisions.
pub fn published_state_message(server: &ActionServerProtocol, uav: usize) -> UavStateMsg {
    let grid = &server.core().world().config().grid;
    let (update, state, position, collisions) =
        server.state_report(uav).expect("a state message follows the state's publication");
    let mut msg = state_message(grid, uav, update.t, &position, &state, update.state_index, update.target);
    msg.collisions = collisions;
    msg
}

/// A UAV's pose message at `t`.
pub fn pose_message(p: &Point3<f64>, t: f64) -> PoseStamped {
    PoseStamped {
        header: header(t),
        pose: Pose { position: point(p), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } },
    }
}

/// The default of the action server's `state_period_s`, simulated s.
pub use perpetua_world::protocol::STATE_PERIOD_S;

/// One decision's learning telemetry.
pub fn telemetry_message(
    uav: usize,
    algorithm: perpetua_agent::Algorithm,
    decision: &perpetua_agent::Decision,
    tel: &perpetua_agent::Telemetry,
    t: f64,
    state_index: u64,
) -> LearningTelemetry {
    LearningTelemetry {
        header: header(t),
        uav_id: uav as u32,
        algorithm: algorithm.name().into(),
        eps: decision.eps,
        action: decision.mv.name().into(),
        source: decision.source.name().into(),
        no_plan: decision.no_plan,
        state_index,
        reward: tel.reward,
        cumulative_reward: tel.cumulative_reward,
        pops: tel.rewards as u32,
        states_visited: tel.states_visited as u32,
        decisions: tel.decisions,
    }
}

/// Every bubble of the registry and its state.
pub fn bubbles(world: &World, t: f64) -> Bubbles {
    Bubbles {
        header: header(t),
        bubbles: world
            .bubbles()
            .iter()
            .map(|b| Bubble {
                name: b.name.clone(),
                position: point(&b.position),
                available: b.available,
                popped_at: b.popped_at.map(time).unwrap_or_default(),
            })
            .collect(),
    }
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
