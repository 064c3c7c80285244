//! The configuration, the deterministic in-process engine that drives the
//! nodes' logic (physics, action server, controllers) on a virtual clock,
//! the metrics, and the thesis's experiment with its statistics.
#![warn(missing_docs, unreachable_pub)]

pub mod config;
pub mod episode;
pub mod experiment;
pub mod limit;
pub mod metrics;
pub mod seeds;
pub mod stats;
pub mod sweep;

pub use config::{Config, ConfigError, ExperimentConfig};
pub use episode::{
    run_episode, Engine, EpisodeObserver, EpisodeResult, EpisodeSpec, NoObserver, Sample, UavSample,
};
pub use experiment::{episode_specs, run_episodes, summarize, ExperimentSummary};
pub use metrics::{DecisionRecord, EpisodeMetrics};
