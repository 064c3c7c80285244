//! The in-process engine: the protocols of the ROS 2 nodes (physics,
//! action server, one controller per UAV) wired together by an in-memory
//! bus and driven on a virtual clock, in lockstep. The tick order of docs/world.md
//! is the protocols' own (the action server's lockstep scan and
//! the controllers' first-turn rule), the same the node programs follow
//! over DDS. Deterministic: the same seed gives the same episode, bit for
//! bit.

use nalgebra::Point3;
use perpetua_agent::{Algorithm, Controller, ControllerOptions, ControllerOutput, ControllerProtocol};
use perpetua_physics::{Pacing, PhysicsOutput, PhysicsProtocol, PhysicsSim};
use perpetua_world::{
    ActionServerProtocol, Cell, GoalStatus, Move, MoveGoal, ServerOptions, ServerOutput, StateSpace,
};
use serde::Serialize;

use crate::config::Config;
use crate::metrics::{DecisionRecord, EpisodeMetrics};
pub use crate::metrics::{EpisodeResult, Sample, UavSample};
use crate::seeds::{stream_seed_labelled, Component};

/// Which episode to run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct EpisodeSpec {
    /// The algorithm every UAV runs.
    pub algorithm: Algorithm,
    /// Start way-point of each UAV.
    pub starts: Vec<Cell>,
}

impl EpisodeSpec {
    /// The start way-points as the CSV files write them: `(ix iy iz)` each.
    pub fn starts_text(&self) -> String {
        self.starts.iter().map(|c| format!("({} {} {})", c.ix, c.iy, c.iz)).collect::<Vec<_>>().join(" ")
    }
}

/// Each episode with its number among its algorithm's episodes (0, 1, ...
/// per algorithm, in the order given), as the CSV files number them.
pub fn numbered<'a>(
    episodes: impl IntoIterator<Item = &'a EpisodeResult>,
) -> impl Iterator<Item = (usize, &'a EpisodeResult)> {
    let mut next = std::collections::HashMap::<Algorithm, usize>::new();
    episodes.into_iter().map(move |e| {
        let i = next.entry(e.spec.algorithm).or_default();
        *i += 1;
        (*i - 1, e)
    })
}

/// What the graph publishes, as the engine's bus carries it: for recorders
/// (bags) and tests. The contents of an output are read from the protocol
/// that made it, as the node programs read them.
pub trait EpisodeObserver {
    /// Whether it wants what the graph publishes again unchanged (the
    /// states' period, the bubbles every second, the markers), as a bag of
    /// the graph has it. The episode runs the same either way.
    fn wants_republished(&self) -> bool {
        true
    }
    /// The physics published a tick: the poses at `positions` and `/clock`.
    fn on_tick(&mut self, _t: f64, _positions: &[Point3<f64>]) {}
    /// The action server's output.
    fn on_server_output(&mut self, _output: &ServerOutput, _server: &ActionServerProtocol) {}
    /// A controller's output.
    fn on_controller_output(&mut self, _output: &ControllerOutput, _controller: &ControllerProtocol) {}
}

/// An observer that may be absent (its creation failed, or none was asked for).
impl<O: EpisodeObserver> EpisodeObserver for Option<O> {
    fn wants_republished(&self) -> bool {
        self.as_ref().is_some_and(O::wants_republished)
    }
    fn on_tick(&mut self, t: f64, positions: &[Point3<f64>]) {
        if let Some(o) = self {
            o.on_tick(t, positions);
        }
    }
    fn on_server_output(&mut self, output: &ServerOutput, server: &ActionServerProtocol) {
        if let Some(o) = self {
            o.on_server_output(output, server);
        }
    }
    fn on_controller_output(&mut self, output: &ControllerOutput, controller: &ControllerProtocol) {
        if let Some(o) = self {
            o.on_controller_output(output, controller);
        }
    }
}

/// Observes nothing.
pub struct NoObserver;
impl EpisodeObserver for NoObserver {
    fn wants_republished(&self) -> bool {
        false
    }
}

/// The protocols of one episode and the bus between them.
pub struct Engine {
    spec: EpisodeSpec,
    physics: PhysicsProtocol,
    server: ActionServerProtocol,
    controllers: Vec<ControllerProtocol>,
    metrics: EpisodeMetrics,
    started: bool,
    /// Decisions come from outside ([`Engine::decide`]).
    external: bool,
    /// A tick's outputs are being delivered: it waits for decisions from
    /// outside before the action server acknowledges it.
    tick_open: bool,
    failed_moves: u64,
}

impl Engine {
    /// An episode at t = 0 with every UAV at rest at its start, each
    /// running `spec`'s algorithm.
    pub fn new(config: &Config, spec: EpisodeSpec) -> Self {
        Self::with_deciders(config, spec, None)
    }

    /// An episode whose moves are decided outside ([`Self::decide`]); the
    /// streams are seeded with `seed_label` in place of an algorithm name
    /// (the label `q` gives the physics of the experiment's q episodes).
    pub fn external(config: &Config, starts: Vec<Cell>, seed_label: &str) -> Self {
        // The spec's algorithm names no agent here; metrics use it only
        // for Algorithm 1's eps, which external agents report themselves.
        let spec = EpisodeSpec { algorithm: Algorithm::Random, starts };
        Self::with_deciders(config, spec, Some(seed_label))
    }

    /// With the built-in agents of `spec`'s algorithm, or, given the seed
    /// label of `external`, with decisions from outside.
    fn with_deciders(config: &Config, spec: EpisodeSpec, external: Option<&str>) -> Self {
        let grid = &config.world.grid;
        let n = spec.starts.len();
        let starts: Vec<Point3<f64>> = spec.starts.iter().map(|&c| grid.position(c)).collect();
        let label = external.unwrap_or(spec.algorithm.name());
        let seed = |c| stream_seed_labelled(config.seed, label, grid, &spec.starts, c);
        let noise: Vec<u64> = (0..n).map(|u| seed(Component::Physics(u))).collect();
        let space = StateSpace::new(grid, config.world.bubbles.len()).expect("checked by the config loader");
        let options = ControllerOptions { lockstep: true, ..ControllerOptions::default() };
        let controllers = (0..n)
            .map(|u| match external {
                None => {
                    let c = Controller::new(
                        u,
                        spec.algorithm,
                        config.agent,
                        &config.world,
                        seed(Component::Agent(u)),
                    );
                    ControllerProtocol::new(c, space.clone(), n, options)
                }
                Some(_) => ControllerProtocol::external(u, space.clone(), n, options),
            })
            .collect();
        let sim = PhysicsSim::new(config.physics, &starts, &noise);
        Self {
            physics: PhysicsProtocol::new(sim, Pacing::Lockstep, config.duration_s),
            server: ActionServerProtocol::new(
                &config.world,
                config.move_params(),
                n,
                ServerOptions { lockstep: true, ..ServerOptions::default() },
            ),
            controllers,
            metrics: EpisodeMetrics::new(config, spec.algorithm, n),
            started: false,
            external: external.is_some(),
            tick_open: false,
            failed_moves: 0,
            spec,
        }
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.physics.time()
    }

    /// Whether the episode has run its duration.
    pub fn finished(&self) -> bool {
        self.physics.is_finished()
    }

    /// The physics.
    pub fn physics(&self) -> &PhysicsProtocol {
        &self.physics
    }

    /// The action server.
    pub fn server(&self) -> &ActionServerProtocol {
        &self.server
    }

    /// The controller of `uav`: its agent, when it decides in the engine.
    pub fn controller(&self, uav: usize) -> Option<&Controller> {
        self.controllers[uav].controller()
    }

    /// The protocol of `uav`'s controller.
    pub fn controller_protocol(&self, uav: usize) -> &ControllerProtocol {
        &self.controllers[uav]
    }

    /// The metrics now.
    pub fn sample(&self) -> Sample {
        self.metrics.sample(self.time())
    }

    /// Runs one tick: the physics' tick goes to the action server, which
    /// applies the laws and ends the moves due; each controller whose move
    /// ended learns and sends its next goal; the tick is acknowledged and
    /// the physics integrates the next one. At the first call the tick is
    /// t = 0: the laws run once before the first decisions.
    pub fn step(&mut self, observer: &mut (impl EpisodeObserver + ?Sized)) {
        let waiting = self.advance(observer);
        assert!(waiting.is_empty(), "built-in agents decide within their tick");
    }

    /// Runs ticks until a UAV's decision is awaited from outside (their
    /// ids, in order, are returned; answer each with [`Self::decide`]) or
    /// until the end of the tick when every agent decides here (an empty
    /// list). Decisions that come due together in the engine are awaited
    /// together, in the order the engine would have made them.
    pub fn advance(&mut self, observer: &mut (impl EpisodeObserver + ?Sized)) -> Vec<usize> {
        loop {
            if !self.tick_open {
                self.begin_tick(observer);
            }
            // The acknowledgement comes once every UAV has its goal, so a
            // tick left open for decisions has not had it yet.
            match self.deliver(observer) {
                Some(t) => {
                    self.tick_open = false;
                    // Lockstep has no driving clock of its own: the
                    // virtual clock reads the tick's time.
                    self.physics.handle_tick_ack(t, t);
                    self.metrics.end_of_tick(t, self.physics.is_finished());
                    if !self.external || self.physics.is_finished() {
                        return Vec::new();
                    }
                }
                None => {
                    self.tick_open = true;
                    let waiting: Vec<usize> = (0..self.controllers.len())
                        .filter(|&u| self.controllers[u].decision_request().is_some())
                        .collect();
                    assert!(!waiting.is_empty(), "in lockstep a tick ends once every UAV has its next goal");
                    return waiting;
                }
            }
        }
    }

    /// The decision awaited from outside for `uav`: its move, sent as
    /// the UAV's goal when the engine next advances. Refused (the reason
    /// names the legal moves) when `uav` is not awaited or `mv` leaves the
    /// grid.
    pub fn decide(&mut self, uav: usize, mv: Move) -> Result<(), String> {
        let c = self.controllers.get_mut(uav).ok_or_else(|| format!("there is no uav_{uav}"))?;
        c.handle_decision(mv)
    }

    // The protocols' per-tick entry points (`handle_tick`, `handle_tick_ack`,
    // the laws, a move's end, `handle_state`) are `#[inline]` in their
    // crates, so that this loop compiles as one piece, as fat LTO would
    // build it: about 6 % of the instructions (BENCHMARKS.md).
    fn begin_tick(&mut self, observer: &mut (impl EpisodeObserver + ?Sized)) {
        if !self.started {
            self.started = true;
            // Nothing on the in-memory bus is lost: a state is sent again
            // only for an observer that records the graph's publications.
            self.server.set_republish(observer.wants_republished());
            self.physics.start(0.0);
        }
        while let Some(out) = self.physics.poll_output() {
            if let PhysicsOutput::Tick { t, .. } = out {
                observer.on_tick(t, self.physics.positions());
                for c in &mut self.controllers {
                    if c.poll_timeout().is_some_and(|at| at <= t + 1e-9) {
                        c.handle_timeout(t);
                    }
                }
                self.server
                    .handle_tick(t, self.physics.positions())
                    .expect("the physics' own poses are well formed");
            }
        }
    }

    /// Delivers every output until none is left; the tick's
    /// acknowledgement, if the server gave it.
    fn deliver(&mut self, observer: &mut (impl EpisodeObserver + ?Sized)) -> Option<f64> {
        let mut ack = None;
        loop {
            // Whether an output went into the server, which may answer with
            // outputs of its own: else all are delivered (most ticks: an
            // acknowledgement, maybe a state, markers or bubbles). What goes
            // into a controller is answered below, in the same pass.
            let mut fed_server = false;
            while let Some(out) = self.server.poll_output() {
                observer.on_server_output(&out, &self.server);
                if let ServerOutput::TickAck { t } = out {
                    ack = Some(t);
                } else {
                    self.deliver_server_output(out);
                }
            }
            for uav in 0..self.controllers.len() {
                if !self.controllers[uav].has_output() {
                    continue;
                }
                while let Some(out) = self.controllers[uav].poll_output() {
                    observer.on_controller_output(&out, &self.controllers[uav]);
                    fed_server |= self.deliver_controller_output(uav, out);
                }
            }
            if !fed_server {
                return ack;
            }
        }
    }

    /// Delivers `out` to the physics, the controllers or the metrics.
    #[inline]
    fn deliver_server_output(&mut self, out: ServerOutput) {
        match out {
            // The physics' outputs are the next tick's, taken by `begin_tick`.
            ServerOutput::Setpoint { uav, position } => {
                self.physics
                    .handle_setpoint(uav, position)
                    .expect("the action server's setpoints are on the grid");
            }
            ServerOutput::State { uav } => {
                let update = self.server.state_update(uav).expect("published");
                for c in &mut self.controllers {
                    c.handle_state(update);
                }
                self.metrics.on_collisions(uav, self.server.core().world().uav_collisions()[uav]);
            }
            ServerOutput::Reward { pop, .. } => self.metrics.on_pop(pop.uav),
            ServerOutput::GoalEnded { uav, goal } => {
                let g = self.server.goal(uav, goal).expect("an ended goal is remembered");
                self.failed_moves += u64::from(g.status == GoalStatus::Aborted);
                let r = g.result.as_ref().expect("an ended goal has its result");
                let (reward, state, t) = (r.result.reward, r.result.state.clone(), r.t);
                self.controllers[uav].handle_result(reward, state, t);
            }
            ServerOutput::Bubbles
            | ServerOutput::Markers
            | ServerOutput::Feedback { .. }
            | ServerOutput::Statuses { .. }
            | ServerOutput::TickAck { .. }
            | ServerOutput::Log { .. } => {}
        }
    }

    /// Whether `out` went into the server.
    fn deliver_controller_output(&mut self, uav: usize, out: ControllerOutput) -> bool {
        match out {
            ControllerOutput::SendGoal { mv, goal } => {
                let verdict = self.server.handle_goal(uav, goal, Ok(MoveGoal::Step(mv)));
                self.controllers[uav].handle_goal_response(verdict.accepted);
                true
            }
            // Results come straight from the server's outputs.
            ControllerOutput::AwaitResult { .. } => false,
            ControllerOutput::Telemetry { decision, telemetry, .. } => {
                self.metrics.on_decision(uav, DecisionRecord::new(&decision, &telemetry));
                false
            }
            ControllerOutput::Log { .. } => false,
        }
    }

    /// Runs to the end of the episode.
    pub fn run(mut self, observer: &mut (impl EpisodeObserver + ?Sized)) -> EpisodeResult {
        while !self.started || !self.finished() {
            self.step(observer);
        }
        self.result()
    }

    /// The episode so far as a result.
    pub fn result(self) -> EpisodeResult {
        EpisodeResult {
            off_target_pops: self.server.core().off_target_pops(),
            failed_moves: self.failed_moves,
            spec: self.spec,
            samples: self.metrics.into_samples(),
        }
    }
}

/// Runs one episode with no observer.
pub fn run_episode(config: &Config, spec: EpisodeSpec) -> EpisodeResult {
    Engine::new(config, spec).run(&mut NoObserver)
}

#[cfg(test)]
mod tests;
