//! Fixtures for tests of this crate and its dependants.

use crate::config::{BubbleSpec, MoveParams, WorldConfig};
use crate::grid::Grid;

/// The thesis's world (docs/world.md), written out for tests; the
/// defaults users get are the embedded `launch_scripts/worlds/thesis.toml`,
/// which the engine's tests compare with this.
pub fn thesis_world() -> WorldConfig {
    let bubble = |name: &str, position| BubbleSpec { name: name.into(), position };
    WorldConfig {
        grid: Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 },
        bubbles: vec![
            bubble("bubble_1", [-2.0, 0.0, 2.0]),
            bubble("bubble_2", [-1.0, 1.0, 2.0]),
            bubble("bubble_3", [-1.0, 0.0, 3.0]),
        ],
        acceptance_radius: 0.98,
        relapse_time_s: 3.0,
        recent_pop_s: 2.0,
        collision_distance: 0.3,
    }
}

/// The thesis's move judgement (docs/world.md, "The physics stand-in").
pub fn thesis_moves() -> MoveParams {
    MoveParams { waypoint_tolerance: 0.1, move_timeout_s: 10.0 }
}
