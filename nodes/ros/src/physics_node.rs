//! The `physics` node: integrates the UAVs (perpetua-physics), takes each
//! UAV's setpoint, publishes each UAV's pose and `/clock`, paced at a
//! real-time factor, or stepping to each time of an external `/clock`.

use std::time::Duration;

use futures::StreamExt as _;

use anyhow::{bail, Context as _};
use nalgebra::Point3;
use perpetua_engine::seeds::splitmix64;
use perpetua_graph::messages::pose_message;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, PoseStamped};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_physics::{Pacing, PhysicsOutput, PhysicsProtocol, PhysicsSim, RunAhead};
use ros2_client::log::LogLevel;
use ros2_client::ros2::WriteError;
use ros2_client::ParameterValue as P;
use ros2_client::Publisher;

use crate::checkpoint::Checkpoint;
use crate::graph::{latched_qos, point3, seconds, stream_qos, time, uav_topic};
use crate::hop_trace::{self, Step};
use crate::runtime::{self, Allowed, ParamSpec, RosNode};
use crate::{config_params, load_config};

/// The depth of the pose topics (the action server's readers keep as many).
const POSE_DEPTH: usize = 10;

/// How many ticks lockstep may run past the last acknowledged one where no
/// move can end: below the depth of the pose topics, so that no reader
/// loses a pose.
const LOCKSTEP_WINDOW: u64 = POSE_DEPTH as u64 - 2;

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
        )
        .allowed(Allowed::AtLeast(0.0))
        .writable(),
        ParamSpec::new(
            "duration_s",
            P::Double(0.0),
            "stop after this much simulated time; 0: run until stopped",
        )
        .allowed(Allowed::AtLeast(0.0)),
        ParamSpec::new(
            "clock_source",
            P::String("internal".into()),
            "internal: publish /clock; external: follow /clock",
        )
        .allowed(Allowed::Words(&["internal", "external"])),
        ParamSpec::new(
            "lockstep",
            P::Boolean(false),
            "step to tick n+1 only after the action server acknowledged tick n on tick_ack (as fast as the graph can)",
        ),
        ParamSpec::new(
            "start_with_goals",
            P::Boolean(false),
            "real-time pacing: tick 0 waits for its acknowledgement on tick_ack, which the action server sends once \
             every UAV has its first goal, so that the clock starts with the whole graph up (lockstep always waits)",
        ),
        crate::checkpoint::param(),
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
    let grid = &config.world.grid;
    if let Some((i, p)) = starts.iter().enumerate().find(|(_, p)| grid.cell_at(p).is_none()) {
        bail!(
            "parameter 'starts': UAV {i} starts at {:?}, which is not a way-point of the grid; {}",
            <[f64; 3]>::from(*p),
            grid.coordinates_text()
        );
    }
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
    let rtf = ros.f64("real_time_factor");
    let pacing = if lockstep {
        Pacing::Lockstep
    } else if external {
        Pacing::ExternalClock
    } else {
        Pacing::RealTime { factor: rtf }
    };
    let dt = config.physics.dt;
    let sim = PhysicsSim::new(config.physics, &starts, &seeds);
    let mut protocol = PhysicsProtocol::new(sim, pacing, ros.f64("duration_s"));
    if lockstep {
        protocol.set_run_ahead(RunAhead { window: LOCKSTEP_WINDOW });
    }
    if matches!(ros.param("start_with_goals"), P::Boolean(true)) {
        if external {
            bail!("parameters 'start_with_goals' and clock_source 'external' exclude each other: the clock comes from elsewhere");
        }
        protocol.set_start_on_acknowledgement();
    }
    let mut checkpoint = match Checkpoint::open::<PhysicsProtocol>(&ros, "physics")? {
        None => None,
        Some((checkpoint, None)) => Some(checkpoint),
        Some((checkpoint, Some(saved))) => {
            if saved.positions().len() != n {
                bail!(
                    "checkpoint {} holds {} UAVs, not {n}",
                    checkpoint.path().display(),
                    saved.positions().len()
                );
            }
            ros.log(
                LogLevel::Info,
                &format!(
                    "resuming the episode from checkpoint {} at t = {:.2} s",
                    checkpoint.path().display(),
                    saved.time()
                ),
            );
            protocol = saved;
            Some(checkpoint)
        }
    };
    if protocol.is_finished() {
        ros.log(
            LogLevel::Info,
            &format!("episode over at t = {:.2} s (as the checkpoint says)", protocol.time()),
        );
        return Ok(());
    }

    // The node publishes /clock, or follows one published elsewhere.
    let clock_pub = if external { None } else { Some(ros.publisher::<Clock>("clock", &stream_qos(10))?) };
    let clock_sub = if external { Some(ros.subscription::<Clock>("clock", &stream_qos(10))?) } else { None };
    let ack_sub = ros.subscription::<Clock>("tick_ack", &stream_qos(10))?;
    let mut pose_pubs = Vec::new();
    let mut setpoint_subs = Vec::new();
    for uav in 0..n {
        pose_pubs.push(ros.publisher::<PoseStamped>(&uav_topic(uav, "pose"), &stream_qos(POSE_DEPTH))?);
        setpoint_subs.push(ros.subscription::<PointStamped>(&uav_topic(uav, "setpoint"), &latched_qos(1))?);
    }
    ros.log(
        LogLevel::Info,
        &format!("{n} UAVs, dt {dt} s, clock {}", if external { "external" } else { "internal" }),
    );

    let mut stop = ros.stop_requests();
    let mut parameter_sets = ros.parameter_sets();
    let dropped = std::cell::Cell::new(0u64);
    let publish_poses = |protocol: &PhysicsProtocol, t: f64| -> anyhow::Result<()> {
        for (uav, p) in protocol.positions().iter().enumerate() {
            dropped_or_fatal(&ros, &dropped, "a pose", pose_pubs[uav].publish(pose_message(p, t)))?;
        }
        Ok(())
    };
    // Publishes what the protocol put out; true once the episode is over.
    let publish = |protocol: &mut PhysicsProtocol| -> anyhow::Result<bool> {
        while let Some(out) = protocol.poll_output() {
            match out {
                PhysicsOutput::Tick { t, .. } => {
                    hop_trace::stamp(Step::Tick, 0, t);
                    publish_poses(protocol, t)?;
                    if let Some(c) = &clock_pub {
                        dropped_or_fatal(&ros, &dropped, "/clock", c.publish(Clock { clock: time(t) }))?;
                    }
                }
                PhysicsOutput::Finished { t } => {
                    ros.log(LogLevel::Info, &format!("episode over at t = {t:.2} s"));
                    // The last ticks reach every reliable reader before the
                    // node leaves: a reader that lost a sample holds back
                    // the later ones until it is repaired, and RustDDS drops
                    // a writer without lingering (Cyclone lingers up to 1 s,
                    // its WriterLingerDuration).
                    let until = std::time::Instant::now() + LAST_TICK_LINGER;
                    let mut acknowledged = pose_pubs.iter().all(|p| acknowledged_by(p, until));
                    if let Some(c) = &clock_pub {
                        acknowledged &= acknowledged_by(c, until);
                    }
                    if !acknowledged {
                        ros.log(
                            LogLevel::Warn,
                            &format!(
                                "a reader of the poses or /clock had not acknowledged the last tick after {} s; leaving",
                                LAST_TICK_LINGER.as_secs_f64()
                            ),
                        );
                    }
                    return Ok(true);
                }
            }
        }
        Ok(false)
    };
    runtime::block_on(async {
        // The first tick waits until every pose topic has a reader, so that
        // the t = 0 poses are not lost to discovery; a followed clock sets
        // the pace itself.
        if !external {
            let readers =
                futures::future::join_all(pose_pubs.iter().map(|p| p.wait_for_subscription(&ros.node)));
            if let Err(stop) = ros
                .wait_matched("a reader of every UAV's pose topic (the action server)", readers, &mut stop)
                .await
            {
                return stop.end(&ros);
            }
        }
        let start = tokio::time::Instant::now();
        let now = || start.elapsed().as_secs_f64();
        if protocol.is_started() {
            protocol.resume(now());
        } else {
            protocol.start(now());
        }
        if publish(&mut protocol)? {
            return Ok(());
        }
        // Written at most this often (a tick can take microseconds): a
        // restart goes on from at most this much wall time back, and the
        // action server passes over the ticks it had.
        const CHECKPOINT_PERIOD: Duration = Duration::from_millis(50);
        let mut checkpointed = tokio::time::Instant::now() - CHECKPOINT_PERIOD;
        let mut setpoints = runtime::indexed_samples(&setpoint_subs);
        let mut acks = ack_sub.async_stream().boxed_local();
        let mut clock = runtime::optional_samples(clock_sub.as_ref());
        // A tick published before the action server matched is lost: in
        // lockstep it is published again until it is acknowledged, after
        // 0.2 s, then twice as long each time up to 3.2 s (a graph waiting
        // for a goal costs next to nothing).
        const FIRST_RESEND: Duration = Duration::from_millis(200);
        let mut resend_gap = FIRST_RESEND;
        let mut resend_at = tokio::time::Instant::now() + resend_gap;
        let mut rtf_seen = rtf;
        let mut pacing = runtime::PreciseTimer::new()?;
        // Since when the action server has not acknowledged the tick.
        let mut unanswered_since: Option<tokio::time::Instant> = None;
        let mut said_silence = false;
        const SAY_SILENCE_AFTER: Duration = Duration::from_secs(2);
        loop {
            let due = protocol.poll_timeout().map(|due| start + Duration::from_secs_f64(due.max(0.0)));
            let resend = protocol.unacknowledged().map(|_| resend_at);
            tokio::select! {
                stop = &mut stop => return stop.end(&ros),
                Some((uav, sample)) = setpoints.next() => {
                    ros.accept_sample(sample, format_args!("setpoint for UAV {uav}"), |sp| {
                        apply_setpoint(&mut protocol, uav, &sp)
                    });
                }
                Some(sample) = acks.next() => {
                    // The setpoints of the goals that tick brought were
                    // sent before its acknowledgement.
                    take_waiting_setpoints(&ros, &setpoint_subs, &mut protocol);
                    ros.accept_sample(sample, format_args!("tick acknowledgement"), |a| {
                        protocol.handle_tick_ack(now(), seconds(&a.clock));
                        Ok(())
                    });
                    unanswered_since = None;
                    if std::mem::take(&mut said_silence) {
                        ros.log(LogLevel::Info, "the action server acknowledges ticks again");
                    }
                    resend_gap = FIRST_RESEND;
                    resend_at = tokio::time::Instant::now() + resend_gap;
                }
                Some(sample) = clock.next() => {
                    // As with an acknowledgement: a setpoint that came
                    // before this tick's clock is applied before the step,
                    // whichever branch `select!` polled first (the bench
                    // saw the clock taken first in 6 % of its ticks).
                    take_waiting_setpoints(&ros, &setpoint_subs, &mut protocol);
                    ros.accept_sample(sample, format_args!("/clock"), |c| {
                        protocol.handle_clock(seconds(&c.clock));
                        Ok(())
                    });
                }
                Some((name, value)) = parameter_sets.recv() => {
                    // A run-time set of the factor takes effect at once; a
                    // bad one is said and the pacing stays as it was.
                    if let ("real_time_factor", P::Double(rtf)) = (name.as_str(), value) {
                        if rtf.to_bits() != rtf_seen.to_bits() {
                            rtf_seen = rtf;
                            if let Err(e) = protocol.set_real_time_factor(now(), rtf) {
                                ros.log(LogLevel::Warn, &format!("parameter 'real_time_factor': {e}"));
                            }
                        }
                    }
                }
                _ = pacing.until(due) => protocol.handle_timeout(now()),
                _ = runtime::deadline(resend) => {
                    if let Some(t) = protocol.unacknowledged() {
                        // Said once per silence: the action server is gone
                        // (it resumes from its checkpoint when started again).
                        let since = *unanswered_since.get_or_insert_with(|| resend_at - resend_gap);
                        if !said_silence && since.elapsed() >= SAY_SILENCE_AFTER {
                            said_silence = true;
                            ros.log(
                                LogLevel::Warn,
                                &format!(
                                    "tick t = {t:.2} s not acknowledged for {:.0} s of wall time (the action server is \
                                     gone, or waits for a goal); waiting, publishing the tick again",
                                    since.elapsed().as_secs_f64()
                                ),
                            );
                        }
                        publish_poses(&protocol, t)?;
                    }
                    resend_gap = (resend_gap * 2).min(Duration::from_millis(3200));
                    resend_at = tokio::time::Instant::now() + resend_gap;
                }
            }
            let over = publish(&mut protocol).context("publishing the tick")?;
            if let Some(c) =
                checkpoint.as_mut().filter(|_| over || checkpointed.elapsed() >= CHECKPOINT_PERIOD)
            {
                c.write(&ros, protocol.sim().tick() * 2 + u64::from(over), &protocol);
                checkpointed = tokio::time::Instant::now();
            }
            if over {
                return Ok(());
            }
        }
    })?
}

/// How long the node waits, at the episode's end, for its last tick to be
/// acknowledged by every reliable reader.
const LAST_TICK_LINGER: Duration = Duration::from_secs(1);

/// Whether every reliable reader of `publisher` has acknowledged all it
/// wrote, waiting until `until` at most.
fn acknowledged_by<M: serde::Serialize>(publisher: &Publisher<M>, until: std::time::Instant) -> bool {
    let left = until.saturating_duration_since(std::time::Instant::now());
    matches!(publisher.wait_for_acknowledgments(left), Ok(true))
}

/// A pose or clock sample that would block (a reliable reader lags, as
/// they do when the physics runs flat out) is dropped and counted, with a
/// warning at the 1st, 2nd, 4th, 8th ... drop: these are streams, the next
/// tick supersedes it, and in lockstep the unacknowledged tick's poses are
/// sent again. Any other failure to publish stops the node.
fn dropped_or_fatal<D: std::fmt::Debug>(
    ros: &RosNode,
    dropped: &std::cell::Cell<u64>,
    what: &str,
    result: Result<(), WriteError<D>>,
) -> anyhow::Result<()> {
    match result {
        Ok(()) => Ok(()),
        Err(WriteError::WouldBlock { .. }) => {
            dropped.set(dropped.get() + 1);
            let n = dropped.get();
            if n.is_power_of_two() {
                ros.log(
                    LogLevel::Warn,
                    &format!("{what} would block (a reader lags): dropped; {n} dropped so far"),
                );
            }
            Ok(())
        }
        Err(e) => Err(anyhow::anyhow!("publishing {what}: {e:?}")),
    }
}

/// Applies every setpoint already received, without waiting; a malformed or
/// non-finite one is dropped with a warning.
fn take_waiting_setpoints(
    ros: &RosNode,
    subs: &[ros2_client::Subscription<PointStamped>],
    protocol: &mut PhysicsProtocol,
) {
    for (uav, sub) in subs.iter().enumerate() {
        ros.take_waiting(sub, format_args!("setpoint for UAV {uav}"), |sp| {
            apply_setpoint(protocol, uav, &sp)
        });
    }
}

/// A setpoint as the protocol takes it (with its stamp, the move's start),
/// or why it is refused.
fn apply_setpoint(protocol: &mut PhysicsProtocol, uav: usize, sp: &PointStamped) -> Result<(), String> {
    hop_trace::stamp(Step::SetpointIn, uav, seconds(&sp.header.stamp));
    protocol.handle_setpoint_at(uav, point3(&sp.point), seconds(&sp.header.stamp)).map_err(|e| e.to_string())
}
