//! The `physics` node: integrates the UAVs (perpetua-physics), takes each
//! UAV's setpoint, publishes each UAV's pose and `/clock`, paced at a
//! real-time factor, or stepping to each time of an external `/clock`.

use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use nalgebra::Point3;
use perpetua_engine::seeds::splitmix64;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, Pose, PoseStamped, Quaternion};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_physics::PhysicsSim;
use ros2_client::log::LogLevel;
use ros2_client::ParameterValue as P;

use crate::graph::{header, latched_qos, point, point3, seconds, stream_qos, time, uav_topic};
use crate::runtime::{ParamSpec, RosNode};
use crate::{config_params, load_config};

/// The parameters of the physics node.
pub fn params() -> Vec<ParamSpec> {
    let mut p = config_params();
    p.extend([
        ParamSpec::new(
            "starts",
            P::DoubleArray(vec![-2.0, 1.0, 2.0, -1.0, 1.0, 3.0]),
            "start positions x,y,z per UAV, m",
        ),
        ParamSpec::new(
            "seed",
            P::Integer(1),
            "seeds UAV i's noise as splitmix64(seed + i) when noise_seeds is empty",
        ),
        ParamSpec::new(
            "noise_seeds",
            P::IntegerArray(vec![]),
            "one noise seed per UAV (what the experiment uses)",
        ),
        ParamSpec::new(
            "real_time_factor",
            P::Double(1.0),
            "simulated seconds per wall second; 0: as fast as possible",
        ),
        ParamSpec::new(
            "duration_s",
            P::Double(0.0),
            "stop after this much simulated time; 0: run until stopped",
        ),
        ParamSpec::new(
            "clock_source",
            P::String("internal".into()),
            "internal: publish /clock; external: follow /clock",
        ),
        ParamSpec::new(
            "lockstep",
            P::Boolean(false),
            "step to tick n+1 only after the action server acknowledged tick n on tick_ack (as fast as the graph can)",
        ),
    ]);
    p
}

/// Runs the physics node until its duration is over (or forever).
pub fn run(args: Vec<String>) -> anyhow::Result<()> {
    let mut ros = RosNode::start("physics", &params(), args)?;
    let config = load_config(&ros)?;
    let flat = ros.f64s("starts");
    if flat.is_empty() || flat.len() % 3 != 0 {
        bail!(
            "parameter 'starts' must hold x, y, z for each UAV (a multiple of 3 doubles); got {}",
            flat.len()
        );
    }
    let starts: Vec<Point3<f64>> = flat.chunks(3).map(|c| Point3::new(c[0], c[1], c[2])).collect();
    let n = starts.len();
    let mut seeds: Vec<u64> = ros.i64s("noise_seeds").into_iter().map(|s| s as u64).collect();
    if seeds.is_empty() {
        let seed = ros.i64("seed") as u64;
        seeds = (0..n as u64).map(|i| splitmix64(seed.wrapping_add(i))).collect();
    }
    if seeds.len() != n {
        bail!("parameter 'noise_seeds' has {} seeds for {n} UAVs", seeds.len());
    }
    let external = match ros.string("clock_source").as_str() {
        "internal" => false,
        "external" => true,
        other => bail!("parameter 'clock_source' is '{other}'; allowed: internal, external"),
    };
    let lockstep = matches!(ros.param("lockstep"), P::Boolean(true));
    if lockstep && external {
        bail!("parameters 'lockstep' and clock_source 'external' exclude each other: the clock comes from one place");
    }
    let mut sim = PhysicsSim::new(config.physics, &starts, &seeds);
    let dt = config.physics.dt;

    // The node publishes /clock, or follows one published elsewhere.
    let clock_pub = if external { None } else { Some(ros.publisher::<Clock>("clock", &stream_qos(10))?) };
    let clock_sub = if external { Some(ros.subscription::<Clock>("clock", &stream_qos(10))?) } else { None };
    let ack_sub = ros.subscription::<Clock>("tick_ack", &stream_qos(10))?;
    let mut pose_pubs = Vec::new();
    let mut setpoint_subs = Vec::new();
    for uav in 0..n {
        pose_pubs.push(ros.publisher::<PoseStamped>(&uav_topic(uav, "pose"), &stream_qos(10))?);
        setpoint_subs.push(ros.subscription::<PointStamped>(&uav_topic(uav, "setpoint"), &latched_qos(1))?);
    }
    ros.log(
        LogLevel::Info,
        &format!("{n} UAVs, dt {dt} s, clock {}", if external { "external" } else { "internal" }),
    );

    let publish = |sim: &PhysicsSim| -> anyhow::Result<()> {
        let t = sim.time();
        for (uav, p) in sim.positions().iter().enumerate() {
            let msg = PoseStamped {
                header: header(t),
                pose: Pose { position: point(p), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } },
            };
            pose_pubs[uav].publish(msg).map_err(|e| anyhow::anyhow!("publishing a pose: {e:?}"))?;
        }
        if let Some(c) = &clock_pub {
            c.publish(Clock { clock: time(t) }).map_err(|e| anyhow::anyhow!("publishing /clock: {e:?}"))?;
        }
        Ok(())
    };
    // Give the others a moment to match before the first tick, so that the
    // t = 0 poses are not lost to discovery.
    std::thread::sleep(Duration::from_millis(500));
    publish(&sim)?;

    let duration = ros.f64("duration_s");
    let mut paced_from = (Instant::now(), sim.tick(), ros.f64("real_time_factor"));
    let mut external_target = 0.0;
    let mut last_publish = Instant::now();
    let over = |sim: &PhysicsSim| duration > 0.0 && sim.time() + dt / 2.0 > duration;
    loop {
        drain_setpoints(&ros, &setpoint_subs, &mut sim);
        // Over once the next step would pass the duration; in lockstep only
        // after the last tick was acknowledged (below), so that the
        // decisions it brought are made.
        if !lockstep && over(&sim) {
            ros.log(LogLevel::Info, &format!("episode over at t = {:.2} s", sim.time()));
            return Ok(());
        }
        if lockstep {
            // The action server acknowledges each tick once it has applied
            // the laws and has the next goal of every UAV whose move ended.
            let mut acked = false;
            while let Ok(Some((a, _))) = ack_sub.take() {
                acked |= (seconds(&a.clock) - sim.time()).abs() < dt / 4.0;
            }
            if !acked {
                // A tick published before the action server matched is
                // lost: publish it again until it is acknowledged.
                if last_publish.elapsed() > Duration::from_millis(200) {
                    publish(&sim)?;
                    last_publish = Instant::now();
                }
                std::thread::sleep(Duration::from_micros(50));
                continue;
            }
            // The setpoints of the goals that tick brought were sent before
            // its acknowledgement.
            drain_setpoints(&ros, &setpoint_subs, &mut sim);
        } else if let Some(sub) = &clock_sub {
            while let Ok(Some((c, _))) = sub.take() {
                external_target = seconds(&c.clock);
            }
            if sim.time() + dt / 2.0 > external_target {
                std::thread::sleep(Duration::from_micros(500));
                continue;
            }
        } else {
            let rtf = ros.f64("real_time_factor");
            if rtf != paced_from.2 {
                paced_from = (Instant::now(), sim.tick(), rtf);
            }
            if rtf > 0.0 {
                let due = Duration::from_secs_f64((sim.tick() + 1 - paced_from.1) as f64 * dt / rtf);
                let elapsed = paced_from.0.elapsed();
                if elapsed < due {
                    std::thread::sleep((due - elapsed).min(Duration::from_millis(5)));
                    continue;
                }
            }
        }
        if lockstep && over(&sim) {
            ros.log(LogLevel::Info, &format!("episode over at t = {:.2} s", sim.time()));
            return Ok(());
        }
        sim.step();
        publish(&sim).context("publishing the tick")?;
        last_publish = Instant::now();
    }
}

/// Applies every setpoint received; a malformed or non-finite one is
/// dropped with a warning.
fn drain_setpoints(ros: &RosNode, subs: &[ros2_client::Subscription<PointStamped>], sim: &mut PhysicsSim) {
    for (uav, sub) in subs.iter().enumerate() {
        ros.take_all(sub, &format!("setpoint for UAV {uav}"), |sp| {
            let p = point3(&sp.point);
            if !p.iter().all(|v| v.is_finite()) {
                return Err("not finite".into());
            }
            sim.set_setpoint(uav, p);
            Ok(())
        });
    }
}
