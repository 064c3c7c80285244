//! The physics node's protocol as a value (sans-IO, in the style of
//! quinn-proto): when to integrate the next tick, and what to publish.
//!
//! Events go in (`handle_*`) with the time of the clock that drives the
//! node (the wall clock in the node program, the virtual clock in the
//! in-process engine); ticks to publish come out of [`PhysicsProtocol::poll_output`];
//! [`PhysicsProtocol::poll_timeout`] says when the next paced tick is due.
//! Nothing here sleeps, reads a clock or does I/O.

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::PhysicsSim;

/// What sets the pace of the ticks.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Pacing {
    /// `factor` simulated seconds per second of the driving clock; 0: as
    /// fast as the driver calls [`PhysicsProtocol::handle_timeout`].
    RealTime {
        /// The real-time factor.
        factor: f64,
    },
    /// Tick n+1 only after the action server acknowledged tick n (as PX4's
    /// simulators do): as fast as the graph can, in the engine's order.
    Lockstep,
    /// Step to each time of a `/clock` published elsewhere.
    ExternalClock,
}

/// What the physics node publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PhysicsOutput {
    /// Tick `tick` at simulated time `t` is integrated: publish every UAV's
    /// pose ([`PhysicsProtocol::positions`]) and, with an internal clock,
    /// `/clock`.
    Tick {
        /// Ticks since the start.
        tick: u64,
        /// Simulated time, s.
        t: f64,
    },
    /// The episode's duration is over at `t`: the node stops.
    Finished {
        /// Simulated time of the last tick, s.
        t: f64,
    },
}

/// Why an input was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicsInputError {
    /// A setpoint for a UAV that does not exist.
    #[error("there is no UAV {uav}; UAV ids are 0 to {}", .count - 1)]
    UnknownUav {
        /// The id given.
        uav: usize,
        /// How many UAVs there are.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("setpoint {0:?} is not finite")]
    NotFinite([f64; 3]),
    /// A real-time factor below 0 or not finite.
    #[error("real_time_factor {0} must be finite and at least 0")]
    BadFactor(f64),
}

/// Slack of the run-ahead's move-end test: a tick whose poses are this
/// close to ending a move waits for its acknowledgement. It covers the
/// action server's own epsilon and the nanoseconds of a setpoint's stamp;
/// stopping when no move ends costs one round trip, never a decision.
const MOVE_END_SLACK: f64 = 1e-6;

/// Lockstep that runs ahead of the acknowledgements where it cannot change
/// what happens ([`PhysicsProtocol::set_run_ahead`]).
///
/// In lockstep the action server's answer to a tick can change the physics
/// only through setpoints, and it sends those when a move ends (a new goal)
/// or is canceled. A move ends at the first tick whose pose is within the
/// way-point tolerance of its setpoint, or when the move timeout has passed
/// since the setpoint's stamp. So the physics steps on without waiting
/// while no tick may end a move, and waits for the acknowledgement of the
/// first tick that may (or of a tick where a UAV has no move): the ticks,
/// setpoints and decisions are those of per-tick lockstep. `window` bounds
/// how far it runs past the last acknowledged tick, so that a reader keeping
/// the last few poses loses none. A cancel from outside the graph takes
/// effect up to `window` ticks later than in per-tick lockstep.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunAhead {
    /// At most this many ticks past the last acknowledged one (at least 1).
    pub window: u64,
}

/// The physics node's logic: the simulation, its pacing and its duration.
///
/// It serialises (serde) to what a restarted node needs to go on: the
/// UAVs' poses and velocities, their noise streams, the simulated time and
/// the lockstep window; after reading one back, call [`Self::resume`].
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PhysicsProtocol {
    sim: PhysicsSim,
    pacing: Pacing,
    /// Stop once the next step would pass this much simulated time; 0: never.
    duration: f64,
    started: bool,
    finished: bool,
    /// Real-time pacing counts from this driving-clock time and tick.
    paced_from: (f64, u64),
    /// The latest external clock time.
    external_target: f64,
    /// Lockstep: the last tick published is waiting for its acknowledgement.
    awaiting_ack: bool,
    /// Lockstep running ahead: the window, each UAV's move as its setpoints
    /// give it (way-point, stamp), the last acknowledged tick.
    run_ahead: Option<RunAhead>,
    moves: Vec<Option<(Point3<f64>, f64)>>,
    acked_tick: Option<u64>,
    /// Real-time pacing: tick 0 waits for its acknowledgement
    /// ([`Self::set_start_on_acknowledgement`]).
    #[serde(default)]
    start_on_ack: bool,
    #[serde(skip)]
    outputs: VecDeque<PhysicsOutput>,
}

impl PhysicsProtocol {
    /// A protocol around `sim` (at tick 0), paced by `pacing`, stopping after
    /// `duration` simulated seconds (0: never).
    pub fn new(sim: PhysicsSim, pacing: Pacing, duration: f64) -> Self {
        Self {
            sim,
            pacing,
            duration,
            started: false,
            finished: false,
            paced_from: (0.0, 0),
            external_target: 0.0,
            awaiting_ack: false,
            run_ahead: None,
            moves: Vec::new(),
            acked_tick: None,
            start_on_ack: false,
            outputs: VecDeque::new(),
        }
    }

    /// Real-time pacing starts only when tick 0 is acknowledged: the action
    /// server acknowledges it once every UAV has its first goal, so the
    /// episode's clock starts with the whole graph up, as in lockstep and
    /// in the in-process engine, not some discovery time earlier. Until
    /// then tick 0 is [`Self::unacknowledged`]. Call before `start`.
    pub fn set_start_on_acknowledgement(&mut self) {
        self.start_on_ack = true;
    }

    /// In lockstep, step on without waiting for acknowledgements where no
    /// move can end ([`RunAhead`]). Moves are known from
    /// [`PhysicsProtocol::handle_setpoint_at`]. Call before `start`.
    pub fn set_run_ahead(&mut self, run_ahead: RunAhead) {
        assert!(run_ahead.window >= 1, "a run-ahead window of at least one tick");
        self.moves = vec![None; self.sim.positions().len()];
        self.run_ahead = Some(run_ahead);
    }

    /// Publishes tick 0 (the start poses); real-time pacing counts from `now`.
    pub fn start(&mut self, now: f64) {
        if self.started {
            return;
        }
        self.started = true;
        self.paced_from = (now, self.sim.tick());
        self.publish_tick();
        if self.start_on_ack && matches!(self.pacing, Pacing::RealTime { .. }) {
            self.awaiting_ack = true;
        }
    }

    /// Goes on after a restart from a checkpoint, the driving clock now
    /// reading `now`: the current tick is published again (the action
    /// server takes a tick it had as one it had), and real-time pacing
    /// counts from it.
    pub fn resume(&mut self, now: f64) {
        self.paced_from = (now, self.sim.tick());
        if self.started && !self.finished {
            self.outputs.push_back(PhysicsOutput::Tick { tick: self.sim.tick(), t: self.sim.time() });
        }
    }

    /// Whether the first tick was published.
    pub fn is_started(&self) -> bool {
        self.started
    }

    /// The simulation.
    pub fn sim(&self) -> &PhysicsSim {
        &self.sim
    }

    /// Measured positions, by UAV id.
    #[inline]
    pub fn positions(&self) -> &[Point3<f64>] {
        self.sim.positions()
    }

    /// Simulated time, s.
    #[inline]
    pub fn time(&self) -> f64 {
        self.sim.time()
    }

    /// Whether the duration is over (the node stops).
    #[inline]
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// In lockstep, the simulated time of the tick still waiting for its
    /// acknowledgement, or (running ahead) of the last tick when the window
    /// is full: a driver whose transport can lose samples (the first after
    /// discovery, those to an action server that died) publishes it again;
    /// its acknowledgement moves the whole window.
    pub fn unacknowledged(&self) -> Option<f64> {
        let window_full = self.run_ahead.is_some() && self.started && !self.finished && !self.may_run_ahead();
        let waits = match self.pacing {
            Pacing::Lockstep => self.awaiting_ack || window_full,
            // Only tick 0 waits, for the first goals.
            Pacing::RealTime { .. } => self.awaiting_ack,
            Pacing::ExternalClock => false,
        };
        waits.then(|| self.sim.time())
    }

    /// A setpoint as the action server sends it with a move: the way-point
    /// and the simulated time the move started (its stamp). Running ahead
    /// in lockstep, the physics tests each tick against this move's end.
    pub fn handle_setpoint_at(
        &mut self,
        uav: usize,
        p: Point3<f64>,
        started_at: f64,
    ) -> Result<(), PhysicsInputError> {
        self.handle_setpoint(uav, p)?;
        if let Some(m) = self.moves.get_mut(uav) {
            *m = Some((p, started_at));
        }
        Ok(())
    }

    /// A UAV's new position setpoint (from the action server).
    #[inline]
    pub fn handle_setpoint(&mut self, uav: usize, p: Point3<f64>) -> Result<(), PhysicsInputError> {
        let count = self.sim.positions().len();
        if uav >= count {
            return Err(PhysicsInputError::UnknownUav { uav, count });
        }
        if !p.iter().all(|v| v.is_finite()) {
            return Err(PhysicsInputError::NotFinite([p.x, p.y, p.z]));
        }
        self.sim.set_setpoint(uav, p);
        Ok(())
    }

    /// The action server acknowledged the tick at `t`, the driving clock
    /// reading `now`: the laws ran and every UAV whose move ended has its
    /// next goal, so the next tick may come (lockstep), or real-time pacing
    /// starts from `now` (tick 0, [`Self::set_start_on_acknowledgement`]).
    /// An acknowledgement of any other tick is ignored.
    #[inline]
    pub fn handle_tick_ack(&mut self, now: f64, t: f64) {
        let dt = self.sim.params().dt;
        if self.pacing == Pacing::ExternalClock {
            return;
        }
        if self.pacing == Pacing::Lockstep && self.run_ahead.is_some() {
            // Any tick up to the current one: it moves the window.
            let tick = (t / dt).round();
            if tick >= 0.0 && tick <= self.sim.tick() as f64 && (t - tick * dt).abs() < dt / 4.0 {
                self.acked_tick = self.acked_tick.max(Some(tick as u64));
            }
        }
        if !self.awaiting_ack || (t - self.sim.time()).abs() >= dt / 4.0 {
            return;
        }
        self.awaiting_ack = false;
        match self.pacing {
            // Tick 0's: the pace counts from now.
            Pacing::RealTime { .. } => self.paced_from = (now, self.sim.tick()),
            _ if self.over() => self.finish(),
            _ if self.run_ahead.is_none() => self.step(),
            _ => {}
        }
    }

    /// An external `/clock` says `t`: integrate up to it.
    pub fn handle_clock(&mut self, t: f64) {
        if self.pacing != Pacing::ExternalClock || !self.started {
            return;
        }
        self.external_target = self.external_target.max(t);
        let dt = self.sim.params().dt;
        while !self.finished && self.sim.time() + dt / 2.0 <= self.external_target {
            self.step();
        }
    }

    /// A new real-time factor from `now` on (a parameter set at run time).
    pub fn set_real_time_factor(&mut self, now: f64, factor: f64) -> Result<(), PhysicsInputError> {
        if !factor.is_finite() || factor < 0.0 {
            return Err(PhysicsInputError::BadFactor(factor));
        }
        if let Pacing::RealTime { factor: old } = self.pacing {
            if old != factor {
                self.pacing = Pacing::RealTime { factor };
                self.paced_from = (now, self.sim.tick());
            }
        }
        Ok(())
    }

    /// The driving-clock time at which the next tick is due (real-time
    /// pacing); `None` when the next tick waits for an event.
    pub fn poll_timeout(&self) -> Option<f64> {
        match self.pacing {
            Pacing::RealTime { factor } if self.started && !self.finished && !self.awaiting_ack => {
                if factor == 0.0 {
                    return Some(self.paced_from.0);
                }
                let dt = self.sim.params().dt;
                let ticks = (self.sim.tick() + 1 - self.paced_from.1) as f64;
                Some(self.paced_from.0 + ticks * dt / factor)
            }
            // Running ahead: due at once, whatever the driving clock says.
            Pacing::Lockstep if self.may_run_ahead() => Some(f64::NEG_INFINITY),
            _ => None,
        }
    }

    /// Lockstep running ahead: whether the next tick may be integrated now.
    fn may_run_ahead(&self) -> bool {
        let Some(r) = self.run_ahead else { return false };
        self.started
            && !self.finished
            && !self.awaiting_ack
            && self.acked_tick.is_some_and(|a| self.sim.tick() < a + r.window)
    }

    /// Whether the current tick may end a move, or a UAV has none: then the
    /// action server's answer to it may change the physics. The test is the
    /// action server's own (`ActionServer::finish_move` in perpetua-world,
    /// which this crate does not depend on), widened by `MOVE_END_SLACK`.
    fn may_end_a_move(&self) -> bool {
        let (p, t) = (self.sim.params(), self.sim.time());
        self.moves.iter().zip(self.sim.positions()).any(|(m, position)| match m {
            None => true,
            Some((target, started_at)) => {
                (target - position).norm() <= p.waypoint_tolerance + MOVE_END_SLACK
                    || t - started_at + MOVE_END_SLACK >= p.move_timeout_s
            }
        })
    }

    /// The driving clock reads `now`: integrate every tick due by then
    /// (one, as fast as possible, with a factor of 0).
    pub fn handle_timeout(&mut self, now: f64) {
        if self.pacing == Pacing::Lockstep {
            if self.may_run_ahead() {
                self.step();
            }
            return;
        }
        let Pacing::RealTime { factor } = self.pacing else { return };
        if self.awaiting_ack {
            return;
        }
        if factor == 0.0 {
            if self.started && !self.finished {
                self.paced_from.0 = now;
                self.step();
            }
            return;
        }
        while let Some(due) = self.poll_timeout() {
            if due > now {
                break;
            }
            self.step();
        }
    }

    /// What to publish next.
    #[inline]
    pub fn poll_output(&mut self) -> Option<PhysicsOutput> {
        self.outputs.pop_front()
    }

    fn over(&self) -> bool {
        self.duration > 0.0 && self.sim.time() + self.sim.params().dt / 2.0 > self.duration
    }

    fn finish(&mut self) {
        self.finished = true;
        self.outputs.push_back(PhysicsOutput::Finished { t: self.sim.time() });
    }

    #[inline]
    fn step(&mut self) {
        self.sim.step();
        self.publish_tick();
    }

    #[inline]
    fn publish_tick(&mut self) {
        self.outputs.push_back(PhysicsOutput::Tick { tick: self.sim.tick(), t: self.sim.time() });
        match self.pacing {
            // Over once the tick after this one would pass the duration.
            Pacing::RealTime { .. } | Pacing::ExternalClock if self.over() => self.finish(),
            // In lockstep only once this tick is acknowledged, so that the
            // decisions it brings are made; running ahead, the ticks that may
            // bring none need no acknowledgement (but the last does).
            Pacing::Lockstep => {
                self.awaiting_ack = self.run_ahead.is_none() || self.over() || self.may_end_a_move()
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PhysicsParams;

    fn protocol(pacing: Pacing, duration: f64) -> PhysicsProtocol {
        let starts = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        PhysicsProtocol::new(PhysicsSim::new(PhysicsParams::thesis(), &starts, &[1, 2]), pacing, duration)
    }

    fn ticks(p: &mut PhysicsProtocol) -> Vec<PhysicsOutput> {
        std::iter::from_fn(|| p.poll_output()).collect()
    }

    #[test]
    fn real_time_pacing_is_due_at_dt_over_the_factor_on_the_driving_clock() {
        let mut p = protocol(Pacing::RealTime { factor: 2.0 }, 0.0);
        p.start(10.0);
        assert_eq!(ticks(&mut p), [PhysicsOutput::Tick { tick: 0, t: 0.0 }]);
        assert_eq!(p.poll_timeout(), Some(10.01));
        p.handle_timeout(10.005);
        assert!(ticks(&mut p).is_empty());
        // Late by three ticks: all three are integrated and published.
        p.handle_timeout(10.03);
        assert_eq!(ticks(&mut p).len(), 3);
        p.set_real_time_factor(10.03, 1.0).unwrap();
        assert!((p.poll_timeout().unwrap() - 10.05).abs() < 1e-12);
        assert!(p.set_real_time_factor(11.0, -1.0).is_err());
        assert!(p.set_real_time_factor(11.0, f64::NAN).is_err());
    }

    #[test]
    fn real_time_pacing_can_start_on_the_acknowledgement_of_tick_0() {
        let mut p = protocol(Pacing::RealTime { factor: 2.0 }, 0.0);
        p.set_start_on_acknowledgement();
        p.start(10.0);
        assert_eq!(ticks(&mut p), [PhysicsOutput::Tick { tick: 0, t: 0.0 }]);
        // Waiting: no tick is due, however late, and tick 0 is the one to
        // publish again.
        assert_eq!(p.poll_timeout(), None);
        p.handle_timeout(20.0);
        assert!(ticks(&mut p).is_empty());
        assert_eq!(p.unacknowledged(), Some(0.0));
        p.handle_tick_ack(20.5, 0.02); // not tick 0
        assert_eq!(p.poll_timeout(), None);
        // The pace counts from the acknowledgement.
        p.handle_tick_ack(21.0, 0.0);
        assert_eq!(p.unacknowledged(), None);
        assert_eq!(p.poll_timeout(), Some(21.01));
        p.handle_timeout(21.03);
        assert_eq!(ticks(&mut p).len(), 3);
        // Later acknowledgements change nothing.
        p.handle_tick_ack(30.0, p.time());
        assert!((p.poll_timeout().unwrap() - 21.04).abs() < 1e-12);
        // Without the switch, tick 0 waits for nothing.
        let mut q = protocol(Pacing::RealTime { factor: 2.0 }, 0.0);
        q.start(10.0);
        assert_eq!((q.poll_timeout(), q.unacknowledged()), (Some(10.01), None));
    }

    #[test]
    fn lockstep_steps_only_on_the_acknowledgement_of_the_last_tick() {
        let mut p = protocol(Pacing::Lockstep, 0.06);
        p.start(0.0);
        assert_eq!(ticks(&mut p).len(), 1);
        assert_eq!(p.poll_timeout(), None);
        assert_eq!(p.unacknowledged(), Some(0.0));
        p.handle_tick_ack(0.0, 0.02); // not the tick published
        assert!(ticks(&mut p).is_empty());
        for (k, t) in [(1, 0.02), (2, 0.04), (3, 0.06)] {
            p.handle_tick_ack(0.0, p.time());
            assert_eq!(ticks(&mut p), [PhysicsOutput::Tick { tick: k, t: k as f64 * 0.02 }], "{t}");
        }
        // The last tick is over only once acknowledged.
        assert!(!p.is_finished());
        p.handle_tick_ack(0.0, p.time());
        assert!(matches!(ticks(&mut p)[..], [PhysicsOutput::Finished { .. }]));
        assert!(p.is_finished());
    }

    fn run_ahead(window: u64, duration: f64) -> PhysicsProtocol {
        let mut p = protocol(Pacing::Lockstep, duration);
        p.set_run_ahead(RunAhead { window });
        p
    }

    /// Steps while the protocol says a tick is due at once.
    fn run_while_due(p: &mut PhysicsProtocol) -> usize {
        let mut n = 0;
        while p.poll_timeout() == Some(f64::NEG_INFINITY) {
            p.handle_timeout(0.0);
            n += ticks(p).len();
        }
        n
    }

    #[test]
    fn running_ahead_waits_where_a_uav_has_no_move_and_within_the_window_otherwise() {
        let mut p = run_ahead(4, 0.0);
        p.start(0.0);
        assert_eq!(ticks(&mut p).len(), 1);
        // No move known: tick 0 waits for its acknowledgement.
        assert_eq!(p.poll_timeout(), None);
        assert_eq!(p.unacknowledged(), Some(0.0));
        // Moves far away (10 m, started at 0): the physics runs 4 ticks past
        // the last acknowledged one, then waits for the window to move.
        p.handle_setpoint_at(0, Point3::new(10.0, 0.0, 0.0), 0.0).unwrap();
        p.handle_setpoint_at(1, Point3::new(11.0, 0.0, 0.0), 0.0).unwrap();
        p.handle_tick_ack(0.0, 0.0);
        assert_eq!(run_while_due(&mut p), 4);
        assert_eq!(p.sim().tick(), 4);
        // The window is full: its last tick is the one to send again.
        assert_eq!(p.unacknowledged(), Some(p.time()));
        p.handle_tick_ack(0.0, 0.04);
        assert_eq!(run_while_due(&mut p), 2);
        // An acknowledgement of a tick not yet integrated moves nothing.
        p.handle_tick_ack(0.0, 1.0);
        assert_eq!(run_while_due(&mut p), 0);
    }

    #[test]
    fn running_ahead_waits_at_the_first_tick_that_may_end_a_move() {
        let mut p = run_ahead(1000, 0.0);
        p.start(0.0);
        ticks(&mut p);
        // UAV 1 hovers at its way-point, UAV 0 flies to a neighbour.
        p.handle_setpoint_at(0, Point3::new(0.0, 1.0, 0.0), 0.0).unwrap();
        p.handle_setpoint_at(1, Point3::new(1.0, 0.0, 0.0), 0.0).unwrap();
        p.handle_tick_ack(0.0, 0.0);
        assert_eq!(run_while_due(&mut p), 1, "UAV 1 is within the tolerance at once");
        assert_eq!(p.unacknowledged(), Some(p.time()));
        p.handle_setpoint_at(1, Point3::new(5.0, 0.0, 0.0), p.time()).unwrap();
        p.handle_tick_ack(0.0, p.time());
        let n = run_while_due(&mut p);
        let tolerance = p.sim().params().waypoint_tolerance;
        let left = (Point3::new(0.0, 1.0, 0.0) - p.positions()[0]).norm();
        assert!(
            n > 1 && left <= tolerance + MOVE_END_SLACK,
            "waits where UAV 0 arrives: {n} ticks, {left} m left"
        );
        // The tick before it could not end the move: the physics did not wait
        // for it (it ran n ticks without an acknowledgement).
        assert_eq!(p.unacknowledged(), Some(p.time()));
    }

    #[test]
    fn running_ahead_waits_when_a_move_times_out_and_for_the_last_tick() {
        let timeout = PhysicsParams::thesis().move_timeout_s;
        let mut p = run_ahead(1_000_000, timeout + 1.0);
        p.start(0.0);
        ticks(&mut p);
        // Way-points out of reach: the moves end by their timeout.
        p.handle_setpoint_at(0, Point3::new(1e6, 0.0, 0.0), 0.0).unwrap();
        p.handle_setpoint_at(1, Point3::new(1e6, 1.0, 0.0), 0.0).unwrap();
        p.handle_tick_ack(0.0, 0.0);
        run_while_due(&mut p);
        assert!((p.time() - timeout).abs() < 1e-9, "waits at {} s", p.time());
        p.handle_setpoint_at(0, Point3::new(1e6, 0.0, 0.0), p.time()).unwrap();
        p.handle_setpoint_at(1, Point3::new(1e6, 1.0, 0.0), p.time()).unwrap();
        p.handle_tick_ack(0.0, p.time());
        run_while_due(&mut p);
        // The last tick of the duration waits too; its acknowledgement ends it.
        assert!(!p.is_finished());
        p.handle_tick_ack(0.0, p.time());
        assert!(p.is_finished());
    }

    #[test]
    fn an_external_clock_is_followed_tick_by_tick() {
        let mut p = protocol(Pacing::ExternalClock, 0.0);
        p.start(0.0);
        ticks(&mut p);
        p.handle_clock(0.1);
        assert_eq!(ticks(&mut p).len(), 5);
        p.handle_clock(0.05); // the clock went back: nothing
        assert!(ticks(&mut p).is_empty());
        assert!((p.time() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn bad_setpoints_are_refused_and_change_nothing() {
        let mut p = protocol(Pacing::Lockstep, 0.0);
        assert!(p.handle_setpoint(2, Point3::origin()).is_err());
        assert!(p.handle_setpoint(0, Point3::new(f64::NAN, 0.0, 0.0)).is_err());
        p.handle_setpoint(0, Point3::new(0.0, 0.0, 1.0)).unwrap();
        assert_eq!(p.sim().bodies()[0].target, Point3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn a_real_time_run_finishes_when_the_next_step_would_pass_the_duration() {
        let mut p = protocol(Pacing::RealTime { factor: 1.0 }, 0.1);
        p.start(0.0);
        p.handle_timeout(100.0);
        let out = ticks(&mut p);
        assert_eq!(out.len(), 7, "{out:?}"); // ticks 0..=5, then Finished
        assert!(matches!(out[6], PhysicsOutput::Finished { .. }));
        assert_eq!(p.poll_timeout(), None);
    }
}
