//! The UAV agent (docs/learning.md): the state dictionary, Algorithm 1
//! (Q-learning), Algorithm 2 (Q-learning with planning), the random and
//! planner-only baselines, and the thesis's HTN domain (foraging,
//! repulsion) for the general planner of `perpetua-htn`. No I/O, no clock:
//! time and observations come in as arguments; every random choice draws
//! from the controller's own seeded stream.
#![warn(missing_docs, unreachable_pub)]

pub mod controller;
pub mod planner_domain;
pub mod protocol;
pub mod state_dictionary;

pub use controller::{ActionSource, AgentParams, Algorithm, Controller, Decision, SourceCounts, Telemetry};
pub use planner_domain::{PlanningFacts, PlanningState};
pub use protocol::{ControllerOptions, ControllerOutput, ControllerProtocol};
pub use state_dictionary::{ActionValues, StateDictionary};
