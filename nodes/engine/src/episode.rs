//! The in-process engine: the physics, action-server and controller logic
//! of the ROS 2 nodes, wired together directly and stepped in the order of
//! SPEC section 1, on a virtual clock. Deterministic: the same seed gives
//! the same episode, bit for bit.

use nalgebra::Point3;
use perpetua_agent::{Algorithm, Controller, Decision, SourceCounts, Telemetry};
use perpetua_physics::PhysicsSim;
use perpetua_world::{ActionServer, Cell, LawsOutcome, MoveGoal, MoveResult};
use serde::Serialize;

use crate::config::Config;
use crate::seeds::{stream_seed, Component};

/// Which episode to run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct EpisodeSpec {
    /// The algorithm every UAV runs.
    pub algorithm: Algorithm,
    /// Start way-point of each UAV.
    pub starts: Vec<Cell>,
}

/// One UAV's metrics at a sample time (SPEC section 4).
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

    /// Mean over UAVs of the final states visited.
    pub fn states_visited_mean(&self) -> f64 {
        let u = &self.last().uavs;
        u.iter().map(|u| u.states_visited as f64).sum::<f64>() / u.len() as f64
    }
}

/// What the engine did in a tick, for recorders (bags) and tests.
pub trait EpisodeObserver {
    /// After the physics integrated tick `tick` (time `t`).
    fn on_physics(&mut self, _t: f64, _positions: &[Point3<f64>]) {}
    /// After the laws ran at `t` on the UAVs at `positions`.
    fn on_laws(
        &mut self,
        _t: f64,
        _positions: &[Point3<f64>],
        _outcome: &LawsOutcome,
        _server: &ActionServer,
    ) {
    }
    /// A move ended.
    fn on_move_result(&mut self, _t: f64, _result: &MoveResult) {}
    /// A controller decided in the state of dense index `state_index`, and
    /// its move started towards `setpoint`.
    fn on_decision(
        &mut self,
        _t: f64,
        _uav: usize,
        _decision: &Decision,
        _telemetry: &Telemetry,
        _state_index: u64,
        _setpoint: Point3<f64>,
    ) {
    }
}

/// An observer that may be absent (its creation failed, or none was asked for).
impl<O: EpisodeObserver> EpisodeObserver for Option<O> {
    fn on_physics(&mut self, t: f64, positions: &[Point3<f64>]) {
        if let Some(o) = self {
            o.on_physics(t, positions);
        }
    }
    fn on_laws(&mut self, t: f64, positions: &[Point3<f64>], outcome: &LawsOutcome, server: &ActionServer) {
        if let Some(o) = self {
            o.on_laws(t, positions, outcome, server);
        }
    }
    fn on_move_result(&mut self, t: f64, result: &MoveResult) {
        if let Some(o) = self {
            o.on_move_result(t, result);
        }
    }
    fn on_decision(
        &mut self,
        t: f64,
        uav: usize,
        decision: &Decision,
        telemetry: &Telemetry,
        state_index: u64,
        setpoint: Point3<f64>,
    ) {
        if let Some(o) = self {
            o.on_decision(t, uav, decision, telemetry, state_index, setpoint);
        }
    }
}

/// Observes nothing.
pub struct NoObserver;
impl EpisodeObserver for NoObserver {}

/// The node logic of one episode, wired together.
pub struct Engine {
    config: Config,
    spec: EpisodeSpec,
    physics: PhysicsSim,
    server: ActionServer,
    controllers: Vec<Controller>,
    ticks_total: u64,
    started: bool,
    samples: Vec<Sample>,
    next_sample: f64,
    failed_moves: u64,
}

impl Engine {
    /// An episode at t = 0 with every UAV at rest at its start.
    pub fn new(config: &Config, spec: EpisodeSpec) -> Self {
        let grid = &config.world.grid;
        let n = spec.starts.len();
        let starts: Vec<Point3<f64>> = spec.starts.iter().map(|&c| grid.position(c)).collect();
        let seed = |c| stream_seed(config.seed, spec.algorithm, grid, &spec.starts, c);
        let noise: Vec<u64> = (0..n).map(|u| seed(Component::Physics(u))).collect();
        let controllers = (0..n)
            .map(|u| {
                Controller::new(u, spec.algorithm, config.agent, &config.world, seed(Component::Agent(u)))
            })
            .collect();
        Self {
            physics: PhysicsSim::new(config.physics, &starts, &noise),
            server: ActionServer::new(&config.world, config.move_params(), n),
            controllers,
            ticks_total: (config.duration_s / config.physics.dt).round() as u64,
            started: false,
            samples: Vec::new(),
            next_sample: 0.0,
            failed_moves: 0,
            config: config.clone(),
            spec,
        }
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.physics.time()
    }

    /// Whether the episode has run its duration.
    pub fn finished(&self) -> bool {
        self.physics.tick() >= self.ticks_total
    }

    /// The physics.
    pub fn physics(&self) -> &PhysicsSim {
        &self.physics
    }

    /// The action server.
    pub fn server(&self) -> &ActionServer {
        &self.server
    }

    /// The controllers, by UAV id.
    pub fn controllers(&self) -> &[Controller] {
        &self.controllers
    }

    /// Advances one tick: at the first call the laws run once at t = 0 and
    /// every UAV decides; after it, physics, laws, then each UAV whose move
    /// ended learns and decides again, in id order.
    pub fn step(&mut self, observer: &mut dyn EpisodeObserver) {
        if !self.started {
            self.started = true;
            let outcome = self.server.apply_laws(0.0, self.physics.positions());
            observer.on_laws(0.0, self.physics.positions(), &outcome, &self.server);
            for uav in 0..self.controllers.len() {
                self.decide(uav, observer);
            }
        } else {
            self.physics.step();
            let t = self.physics.time();
            observer.on_physics(t, self.physics.positions());
            let outcome = self.server.apply_laws(t, self.physics.positions());
            observer.on_laws(t, self.physics.positions(), &outcome, &self.server);
            for uav in 0..self.controllers.len() {
                if let Some(result) = self.server.finish_move(uav, t, self.physics.positions()) {
                    self.failed_moves += u64::from(!result.success());
                    observer.on_move_result(t, &result);
                    self.controllers[uav].learn(result.reward, &result.state);
                    self.decide(uav, observer);
                }
            }
        }
        self.sample_if_due();
    }

    fn decide(&mut self, uav: usize, observer: &mut dyn EpisodeObserver) {
        let t = self.physics.time();
        let positions = self.physics.positions();
        let state = self.server.state_of(uav, t, positions);
        let others = self.server.others(uav, positions);
        let decision = self.controllers[uav].decide(t, &state, &others);
        let setpoint = self
            .server
            .start_move(uav, MoveGoal::Step(decision.mv), t, positions)
            .expect("a move of the pruned list from an idle UAV is always accepted");
        self.physics.set_setpoint(uav, setpoint);
        let controller = &self.controllers[uav];
        let index = controller.dictionary().index(&state);
        observer.on_decision(t, uav, &decision, controller.telemetry(), index, setpoint);
    }

    fn sample_if_due(&mut self) {
        let t = self.physics.time();
        let last_tick = self.finished();
        if t + 1e-9 >= self.next_sample || last_tick {
            if self.samples.last().is_none_or(|s| s.t < t) {
                self.samples.push(self.sample());
            }
            while self.next_sample <= t + 1e-9 {
                self.next_sample += self.config.experiment.sample_period_s;
            }
        }
    }

    /// The metrics now.
    pub fn sample(&self) -> Sample {
        let t = self.physics.time();
        let uavs = self
            .controllers
            .iter()
            .zip(self.server.pops())
            .map(|(c, &pops)| {
                let tel = c.telemetry();
                UavSample {
                    cumulative_reward: tel.cumulative_reward,
                    pops,
                    states_visited: tel.states_visited,
                    eps: match c.algorithm() {
                        Algorithm::Q => self.config.agent.decaying_eps(t),
                        _ => tel.eps,
                    },
                    decisions: tel.decisions,
                    sources: tel.sources,
                }
            })
            .collect();
        Sample { t, collisions: self.server.world().collisions(), uavs }
    }

    /// Runs to the end of the episode.
    pub fn run(mut self, observer: &mut dyn EpisodeObserver) -> EpisodeResult {
        while !self.started || !self.finished() {
            self.step(observer);
        }
        EpisodeResult {
            off_target_pops: self.server.off_target_pops(),
            failed_moves: self.failed_moves,
            spec: self.spec,
            samples: self.samples,
        }
    }
}

/// Runs one episode with no observer.
pub fn run_episode(config: &Config, spec: EpisodeSpec) -> EpisodeResult {
    Engine::new(config, spec).run(&mut NoObserver)
}

#[cfg(test)]
mod tests;
