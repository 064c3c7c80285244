//! Simulated UAV physics, the stand-in for Gazebo + PX4 (docs/world.md,
//! "The physics stand-in").
//!
//! Each UAV is a point mass flown by a PI position controller with a
//! first-order velocity response and Gaussian velocity noise, integrated
//! at a fixed step. No I/O and no clock: [`PhysicsSim::step`] advances
//! simulated time by one tick; the node or the engine decides when.
#![warn(missing_docs, unreachable_pub)]

pub mod protocol;

pub use protocol::{Pacing, PhysicsInputError, PhysicsOutput, PhysicsProtocol, RunAhead};

use nalgebra::{Point3, Vector3};
use rand::{distr::Distribution, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// The physics constants, every one configurable.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsParams {
    /// Integration step, simulated seconds.
    pub dt: f64,
    /// Proportional gain, 1/s.
    pub kp: f64,
    /// Integral gain, 1/s^2.
    pub ki: f64,
    /// Speed limit of the commanded velocity, m/s.
    pub v_max: f64,
    /// Time constant of the velocity response, s.
    pub tau: f64,
    /// Velocity noise density, m/s per sqrt(s).
    pub sigma: f64,
    /// A move is complete within this distance of its target, m.
    pub waypoint_tolerance: f64,
    /// A move not complete after this long fails, s.
    pub move_timeout_s: f64,
}

impl PhysicsParams {
    /// The thesis stand-in's defaults (docs/world.md, "The physics stand-in"), for tests; users
    /// get them from the embedded configuration file.
    pub const fn thesis() -> Self {
        Self {
            dt: 0.02,
            kp: 1.0,
            ki: 0.1,
            v_max: 0.5,
            tau: 0.3,
            sigma: 0.05,
            waypoint_tolerance: 0.1,
            move_timeout_s: 10.0,
        }
    }
}

/// One UAV's dynamic state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Body {
    /// Position, m.
    pub position: Point3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// The controller's integral of the error, m s.
    pub integral: Vector3<f64>,
    /// The position setpoint.
    pub target: Point3<f64>,
}

impl Body {
    /// At rest at `position`, holding it.
    pub fn at_rest(position: Point3<f64>) -> Self {
        Self { position, velocity: Vector3::zeros(), integral: Vector3::zeros(), target: position }
    }

    /// One step of the controller and the dynamics; `noise` is a draw of
    /// N(0, 1) per axis.
    #[inline]
    pub fn integrate(&mut self, params: &PhysicsParams, noise: Vector3<f64>) {
        let dt = params.dt;
        let error = self.target - self.position;
        self.integral += error * dt;
        let mut v_cmd = error * params.kp + self.integral * params.ki;
        let speed = v_cmd.norm();
        if speed > params.v_max {
            v_cmd *= params.v_max / speed;
        }
        let w = noise * (params.sigma * dt.sqrt());
        self.velocity += (v_cmd - self.velocity) * (dt / params.tau) + w;
        self.position += self.velocity * dt;
    }
}

/// The physics of every UAV, each with its own seeded noise stream.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PhysicsSim {
    params: PhysicsParams,
    bodies: Vec<Body>,
    positions: Vec<Point3<f64>>,
    noise: Vec<ChaCha8Rng>,
    tick: u64,
}

impl PhysicsSim {
    /// UAVs at rest at `starts`; `noise_seeds[i]` seeds UAV i's noise
    /// (ChaCha8). Time starts at tick 0.
    pub fn new(params: PhysicsParams, starts: &[Point3<f64>], noise_seeds: &[u64]) -> Self {
        assert_eq!(starts.len(), noise_seeds.len(), "one noise seed per UAV");
        Self {
            params,
            bodies: starts.iter().map(|&p| Body::at_rest(p)).collect(),
            positions: starts.to_vec(),
            noise: noise_seeds.iter().map(|&s| ChaCha8Rng::seed_from_u64(s)).collect(),
            tick: 0,
        }
    }

    /// The constants.
    pub fn params(&self) -> &PhysicsParams {
        &self.params
    }

    /// Ticks integrated so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time, s: ticks times dt, so it does not drift by summation.
    #[inline]
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.params.dt
    }

    /// Measured positions, by UAV id.
    #[inline]
    pub fn positions(&self) -> &[Point3<f64>] {
        &self.positions
    }

    /// The UAVs' dynamic states.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Sets a UAV's position setpoint; the integrator resets when it changes.
    pub fn set_setpoint(&mut self, uav: usize, target: Point3<f64>) {
        let body = &mut self.bodies[uav];
        if body.target != target {
            body.target = target;
            body.integral = Vector3::zeros();
        }
    }

    /// Integrates every UAV, in id order, by one tick.
    #[inline]
    pub fn step(&mut self) {
        for ((body, rng), pos) in self.bodies.iter_mut().zip(&mut self.noise).zip(&mut self.positions) {
            // The distribution's own `sample`, not `Rng::sample`: the same
            // draws, and the compiler inlines this form (-10 M instructions
            // in 8 episodes, BENCHMARKS.md).
            let x: f64 = StandardNormal.sample(rng);
            let y: f64 = StandardNormal.sample(rng);
            let z: f64 = StandardNormal.sample(rng);
            let noise = Vector3::new(x, y, z);
            body.integrate(&self.params, noise);
            *pos = body.position;
        }
        self.tick += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flies one UAV 1 m and returns the time to the way-point tolerance.
    fn one_metre_move(seed: u64) -> Option<f64> {
        let params = PhysicsParams::thesis();
        let mut sim = PhysicsSim::new(params, &[Point3::new(-2.0, 0.0, 2.0)], &[seed]);
        let target = Point3::new(-1.0, 0.0, 2.0);
        sim.set_setpoint(0, target);
        while sim.time() < params.move_timeout_s {
            sim.step();
            if (target - sim.positions()[0]).norm() <= params.waypoint_tolerance {
                return Some(sim.time());
            }
        }
        None
    }

    #[test]
    fn mean_one_metre_move_takes_2_0_to_2_4_s() {
        let times: Vec<f64> = (0..200).map(|s| one_metre_move(s).expect("completes")).collect();
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        assert!((2.0..=2.4).contains(&mean), "mean {mean}");
        // The noise makes moves differ.
        assert!(times.iter().any(|&t| (t - mean).abs() > 0.02));
    }

    #[test]
    fn unreachable_target_is_never_reached() {
        // A UAV whose speed limit is tiny cannot make 1 m in 10 s.
        let params = PhysicsParams { v_max: 0.05, ..PhysicsParams::thesis() };
        let mut sim = PhysicsSim::new(params, &[Point3::origin()], &[7]);
        sim.set_setpoint(0, Point3::new(1.0, 0.0, 0.0));
        while sim.time() < params.move_timeout_s {
            sim.step();
        }
        assert!((Point3::new(1.0, 0.0, 0.0) - sim.positions()[0]).norm() > 0.1);
    }

    #[test]
    fn same_seed_same_trajectory_bit_for_bit() {
        let run = |seed| {
            let mut sim = PhysicsSim::new(
                PhysicsParams::thesis(),
                &[Point3::origin(), Point3::new(1.0, 0.0, 0.0)],
                &[seed, seed + 1],
            );
            sim.set_setpoint(0, Point3::new(0.0, 1.0, 0.0));
            for _ in 0..500 {
                sim.step();
            }
            sim.positions().iter().map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }

    #[test]
    fn integrator_resets_only_when_the_target_changes() {
        let mut sim = PhysicsSim::new(PhysicsParams::thesis(), &[Point3::origin()], &[1]);
        let t = Point3::new(1.0, 0.0, 0.0);
        sim.set_setpoint(0, t);
        sim.step();
        let i = sim.bodies()[0].integral;
        assert!(i.norm() > 0.0);
        sim.set_setpoint(0, t);
        assert_eq!(sim.bodies()[0].integral, i);
        sim.set_setpoint(0, Point3::origin());
        assert_eq!(sim.bodies()[0].integral, Vector3::zeros());
    }

    #[test]
    fn speed_is_limited() {
        let params = PhysicsParams { sigma: 0.0, ..PhysicsParams::thesis() };
        let mut sim = PhysicsSim::new(params, &[Point3::origin()], &[1]);
        sim.set_setpoint(0, Point3::new(100.0, 0.0, 0.0));
        for _ in 0..1000 {
            sim.step();
            assert!(sim.bodies()[0].velocity.norm() <= params.v_max + 1e-12);
        }
    }
}
