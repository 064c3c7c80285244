//! What is measured (docs/metrics.md), rebuilt from the graph's events: each
//! decision's telemetry, each reward event and each UAV's collision count,
//! sampled at the end of a tick. The in-process engine feeds it from the
//! protocols' outputs; `--engine dds` feeds it the same events read from
//! the topics, so both engines measure with this one code.

use perpetua_agent::{ActionSource, AgentParams, Algorithm, Decision, SourceCounts, Telemetry};
use serde::Serialize;

use crate::config::Config;
use crate::episode::EpisodeSpec;

/// One UAV's metrics at a sample time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UavSample {
    /// R = sum_k d^k r_k over finished moves.
    pub cumulative_reward: f64,
    /// Bubbles credited (undiscounted), finished moves or not.
    pub pops: u32,
    /// Entries in the state dictionary.
    pub states_visited: usize,
    /// The exploration factor in force.
    pub eps: f64,
    /// Decisions made.
    pub decisions: u64,
    /// Where the actions came from.
    pub sources: SourceCounts,
}

/// The metrics of every UAV at one simulated time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sample {
    /// Simulated time, s.
    pub t: f64,
    /// Collision events so far.
    pub collisions: u64,
    /// By UAV id.
    pub uavs: Vec<UavSample>,
}

/// The window of the final pop rate, simulated s.
pub const FINAL_WINDOW_S: f64 = 60.0;

/// Pops per second of `pops` made in the last `window_s` of an episode of
/// `duration_s` (the whole episode if shorter).
pub fn pop_rate(pops: u32, duration_s: f64, window_s: f64) -> f64 {
    f64::from(pops) / duration_s.clamp(f64::MIN_POSITIVE, window_s)
}

/// A finished episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeResult {
    /// What ran.
    pub spec: EpisodeSpec,
    /// Samples every `sample_period_s` from t = 0, and at the end.
    pub samples: Vec<Sample>,
    /// Pops made from a way-point other than the bubble's.
    pub off_target_pops: u64,
    /// Moves that timed out.
    pub failed_moves: u64,
}

impl EpisodeResult {
    /// The last sample: the episode's final metrics.
    pub fn last(&self) -> &Sample {
        self.samples.last().expect("an episode has at least the t = 0 sample")
    }

    /// Sum over UAVs of the final cumulative reward.
    pub fn cumulative_reward_sum(&self) -> f64 {
        self.last().uavs.iter().map(|u| u.cumulative_reward).sum()
    }

    /// Sum over UAVs of the final pops.
    pub fn pops_sum(&self) -> u32 {
        self.last().uavs.iter().map(|u| u.pops).sum()
    }

    /// Summed pops in the last `window_s` simulated seconds (after the
    /// sample `window_s` before the end; the whole episode if shorter).
    pub fn pops_in_last(&self, window_s: f64) -> u32 {
        self.pops_sum() - self.pops_sum_at(self.last().t - window_s)
    }

    /// Summed pops per second in the last `window_s` seconds (or the whole
    /// episode if shorter).
    pub fn pop_rate_in_last(&self, window_s: f64) -> f64 {
        pop_rate(self.pops_in_last(window_s), self.last().t, window_s)
    }

    /// Sum over UAVs of the pops at the last sample no later than `t`
    /// (0 before the first).
    pub fn pops_sum_at(&self, t: f64) -> u32 {
        self.samples
            .iter()
            .take_while(|s| s.t <= t + 1e-9)
            .last()
            .map_or(0, |s| s.uavs.iter().map(|u| u.pops).sum())
    }

    /// Mean over UAVs of the final states visited.
    pub fn states_visited_mean(&self) -> f64 {
        let u = &self.last().uavs;
        u.iter().map(|u| u.states_visited as f64).sum::<f64>() / u.len() as f64
    }
}

/// One decision as its telemetry message carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionRecord {
    /// Where the action came from.
    pub source: ActionSource,
    /// The planner was asked and found no plan.
    pub no_plan: bool,
    /// The exploration factor in force.
    pub eps: f64,
    /// R after the moves finished so far.
    pub cumulative_reward: f64,
    /// Entries in the state dictionary.
    pub states_visited: usize,
    /// Decisions made, this one included.
    pub decisions: u64,
}

impl DecisionRecord {
    /// A decision and the controller's telemetry after it.
    pub fn new(decision: &Decision, telemetry: &Telemetry) -> Self {
        Self {
            source: decision.source,
            no_plan: decision.no_plan,
            eps: decision.eps,
            cumulative_reward: telemetry.cumulative_reward,
            states_visited: telemetry.states_visited,
            decisions: telemetry.decisions,
        }
    }
}

#[derive(Debug, Clone, Default)]
struct UavTally {
    last: Option<DecisionRecord>,
    sources: SourceCounts,
    pops: u32,
    collisions: u32,
}

/// The metrics of one episode, built event by event.
#[derive(Debug, Clone)]
pub struct EpisodeMetrics {
    algorithm: Algorithm,
    agent: AgentParams,
    sample_period: f64,
    uavs: Vec<UavTally>,
    samples: Vec<Sample>,
    next_sample: f64,
}

impl EpisodeMetrics {
    /// Nothing measured yet, for `uavs` UAVs running `algorithm`.
    pub fn new(config: &Config, algorithm: Algorithm, uavs: usize) -> Self {
        Self {
            algorithm,
            agent: config.agent,
            sample_period: config.experiment.sample_period_s,
            uavs: vec![UavTally::default(); uavs],
            samples: Vec::new(),
            next_sample: 0.0,
        }
    }

    /// A decision of `uav` (its telemetry).
    pub fn on_decision(&mut self, uav: usize, record: DecisionRecord) {
        let tally = &mut self.uavs[uav];
        match record.source {
            ActionSource::Random => tally.sources.random += 1,
            ActionSource::Optimal => tally.sources.optimal += 1,
            ActionSource::Planner => tally.sources.planner += 1,
        }
        tally.sources.no_plan += u64::from(record.no_plan);
        tally.last = Some(record);
    }

    /// A reward event: a bubble credited to `uav`.
    pub fn on_pop(&mut self, uav: usize) {
        self.uavs[uav].pops += 1;
    }

    /// The collision events `uav` has taken part in so far (its state).
    pub fn on_collisions(&mut self, uav: usize, count: u32) {
        let c = &mut self.uavs[uav].collisions;
        *c = (*c).max(count);
    }

    /// The tick at `t` is over (every event of it is in); `last`: it is
    /// the episode's last. Samples when a sample time has come.
    pub fn end_of_tick(&mut self, t: f64, last: bool) {
        if t + 1e-9 >= self.next_sample || last {
            if self.samples.last().is_none_or(|s| s.t < t) {
                self.samples.push(self.sample(t));
            }
            while self.next_sample <= t + 1e-9 {
                self.next_sample += self.sample_period;
            }
        }
    }

    /// The metrics at `t`, from the events so far.
    pub fn sample(&self, t: f64) -> Sample {
        let uavs = self
            .uavs
            .iter()
            .map(|u| UavSample {
                cumulative_reward: u.last.map_or(0.0, |d| d.cumulative_reward),
                pops: u.pops,
                states_visited: u.last.map_or(0, |d| d.states_visited),
                eps: match self.algorithm {
                    Algorithm::Q => self.agent.decaying_eps(t),
                    _ => u.last.map_or(0.0, |d| d.eps),
                },
                decisions: u.last.map_or(0, |d| d.decisions),
                sources: u.sources,
            })
            .collect();
        // Each collision event counts for both UAVs of the pair.
        let collisions = self.uavs.iter().map(|u| u64::from(u.collisions)).sum::<u64>() / 2;
        Sample { t, collisions, uavs }
    }

    /// The samples taken.
    pub fn into_samples(self) -> Vec<Sample> {
        self.samples
    }
}
