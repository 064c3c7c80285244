//! The laws of the environment (docs/world.md) as plain Rust: the grid,
//! the bubble registry and its proximity index, pops, relapses and
//! collisions, the UAVs' moves and the thesis's 7-field state. No I/O and no
//! clock: simulated time and measured positions come in as arguments.
#![warn(missing_docs, unreachable_pub)]

pub mod action_server;
pub mod config;
pub mod grid;
pub mod laws;
pub mod protocol;
pub mod proximity;
pub mod state;
pub mod testing;

pub use action_server::{
    ActionServer, ActiveMove, MoveEnd, MoveGoal, MoveOutcome, MoveRejection, MoveResult, OtherUav,
};
pub use config::{BubbleSpec, MoveParams, WorldConfig};
pub use grid::{moves_text, Cell, Grid, Move};
pub use laws::{Bubble, LawsOutcome, Pop, World};
pub use protocol::{
    ActionServerProtocol, CancelAnswer, CancelCode, CancelTarget, GoalId, GoalRecord, GoalResult, GoalStatus,
    GoalVerdict, ResultAnswer, ServerOptions, ServerOutput, Severity, StateUpdate,
};
pub use proximity::ProximityIndex;
pub use state::{Direction, StateSpace, TimeReward, UavState};
