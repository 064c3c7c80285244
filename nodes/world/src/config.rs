//! The world's part of the configuration (docs/world.md); the loader that
//! checks it and names bad keys lives in `perpetua-engine`'s `config`.

use serde::{Deserialize, Serialize};

use crate::grid::Grid;

/// A bubble of the registry, the thesis's `sphere_dict` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BubbleSpec {
    /// Model name, e.g. `bubble_1`.
    pub name: String,
    /// Registered place, metres; a way-point of the grid.
    pub position: [f64; 3],
}

/// The laws of the environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// The way-point grid.
    pub grid: Grid,
    /// The bubble registry, in index order (the state's time_reward order).
    pub bubbles: Vec<BubbleSpec>,
    /// r: a bubble pops when a UAV is closer than this; it relapses only
    /// when every UAV is at least this far away. Metres.
    pub acceptance_radius: f64,
    /// A popped bubble relapses no sooner than this after popping. Seconds.
    pub relapse_time_s: f64,
    /// time_reward is 0 for a bubble popped less than this ago, 2 after. Seconds.
    pub recent_pop_s: f64,
    /// Two UAVs closer than this count as a collision event. Metres.
    pub collision_distance: f64,
}

/// How the action server judges a move (docs/world.md, "The physics stand-in").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MoveParams {
    /// A move is complete when the UAV is this close to its target. Metres.
    pub waypoint_tolerance: f64,
    /// A move not complete after this long fails. Seconds.
    pub move_timeout_s: f64,
}

/// Tolerance for comparing simulated times that are sums of ticks: a
/// relapse due at exactly 3 s must not wait one tick for rounding.
pub const TIME_EPSILON: f64 = 1e-9;
