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
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// The physics node's logic: the simulation, its pacing and its duration.
#[derive(Debug, Clone)]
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
            outputs: VecDeque::new(),
        }
    }

    /// Publishes tick 0 (the start poses); real-time pacing counts from `now`.
    pub fn start(&mut self, now: f64) {
        if self.started {
            return;
        }
        self.started = true;
        self.paced_from = (now, self.sim.tick());
        self.publish_tick();
    }

    /// The simulation.
    pub fn sim(&self) -> &PhysicsSim {
        &self.sim
    }

    /// Measured positions, by UAV id.
    pub fn positions(&self) -> &[Point3<f64>] {
        self.sim.positions()
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.sim.time()
    }

    /// Whether the duration is over (the node stops).
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// In lockstep, the simulated time of the tick still waiting for its
    /// acknowledgement: a driver whose transport can lose the first
    /// samples after discovery publishes it again.
    pub fn unacknowledged(&self) -> Option<f64> {
        (self.pacing == Pacing::Lockstep && self.awaiting_ack).then(|| self.sim.time())
    }

    /// A UAV's new position setpoint (from the action server).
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

    /// The action server acknowledged the tick at `t` (lockstep): the laws
    /// ran and every UAV whose move ended has its next goal, so the next
    /// tick may come. An acknowledgement of any other tick is ignored.
    pub fn handle_tick_ack(&mut self, t: f64) {
        let dt = self.sim.params().dt;
        if self.pacing != Pacing::Lockstep || !self.awaiting_ack || (t - self.sim.time()).abs() >= dt / 4.0 {
            return;
        }
        self.awaiting_ack = false;
        if self.over() {
            self.finish();
        } else {
            self.step();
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
            Pacing::RealTime { factor } if self.started && !self.finished => {
                if factor == 0.0 {
                    return Some(self.paced_from.0);
                }
                let dt = self.sim.params().dt;
                let ticks = (self.sim.tick() + 1 - self.paced_from.1) as f64;
                Some(self.paced_from.0 + ticks * dt / factor)
            }
            _ => None,
        }
    }

    /// The driving clock reads `now`: integrate every tick due by then
    /// (one, as fast as possible, with a factor of 0).
    pub fn handle_timeout(&mut self, now: f64) {
        let Pacing::RealTime { factor } = self.pacing else { return };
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

    fn step(&mut self) {
        self.sim.step();
        self.publish_tick();
    }

    fn publish_tick(&mut self) {
        self.outputs.push_back(PhysicsOutput::Tick { tick: self.sim.tick(), t: self.sim.time() });
        match self.pacing {
            // Over once the tick after this one would pass the duration.
            Pacing::RealTime { .. } | Pacing::ExternalClock if self.over() => self.finish(),
            // In lockstep only once this tick is acknowledged, so that the
            // decisions it brings are made.
            Pacing::Lockstep => self.awaiting_ack = true,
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
    fn lockstep_steps_only_on_the_acknowledgement_of_the_last_tick() {
        let mut p = protocol(Pacing::Lockstep, 0.06);
        p.start(0.0);
        assert_eq!(ticks(&mut p).len(), 1);
        assert_eq!(p.poll_timeout(), None);
        assert_eq!(p.unacknowledged(), Some(0.0));
        p.handle_tick_ack(0.02); // not the tick published
        assert!(ticks(&mut p).is_empty());
        for (k, t) in [(1, 0.02), (2, 0.04), (3, 0.06)] {
            p.handle_tick_ack(p.time());
            assert_eq!(ticks(&mut p), [PhysicsOutput::Tick { tick: k, t: k as f64 * 0.02 }], "{t}");
        }
        // The last tick is over only once acknowledged.
        assert!(!p.is_finished());
        p.handle_tick_ack(p.time());
        assert!(matches!(ticks(&mut p)[..], [PhysicsOutput::Finished { .. }]));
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
