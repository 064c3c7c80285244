//! Measurements of the graph over DDS for `perpetua bench --dds`: a bare
//! ros2-client round trip (the baseline), the latency from a setpoint to
//! the state update it causes through the physics and the action server
//! processes, and the CPU time of a node process.
//!
//! The measuring side waits on ros2-client's async streams as the nodes do:
//! it does not spin, so on a 2-core machine it takes no core from the
//! processes it measures.

use std::future::Future;
use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use futures::StreamExt as _;
use perpetua_msgs::geometry_msgs::msg::{Point, PointStamped};
use perpetua_msgs::perpetua_msgs::msg::UavState as UavStateMsg;
use perpetua_msgs::ros2::message_type_name;
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{Context, Name, Node, NodeName, NodeOptions};

use crate::graph::{header, latched_qos, seconds, stream_qos, time};
use crate::runtime;

/// Latencies in microseconds, sorted.
pub struct Latencies(pub Vec<f64>);

impl Latencies {
    /// The q-quantile (0..=1).
    pub fn quantile(&self, q: f64) -> f64 {
        let i = ((self.0.len() - 1) as f64 * q).round() as usize;
        self.0[i]
    }

    /// The samples `v`, sorted.
    pub fn sorted(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        Self(v)
    }
}

/// A node of its own participant on `domain`, over loopback.
fn bench_node(domain: u16, name: &str) -> anyhow::Result<Node> {
    let dp = DomainParticipantBuilder::new(domain).with_only_networks([Ipv4Addr::LOCALHOST]).build()?;
    let context = Context::from_domain_participant(dp)?;
    Ok(context.new_node(
        NodeName::new("/", name).expect("a valid name"),
        NodeOptions::new().enable_rosout(false).start_parameter_services(false),
    )?)
}

fn name(n: &str) -> Name {
    Name::parse(n).expect("a valid name")
}

/// A publisher of `M` on `topic`, the topic's QoS the writer's.
fn publisher<M: perpetua_msgs::RosMessage + serde::Serialize>(
    node: &mut Node,
    topic: &str,
    qos: &ros2_client::QosProfile,
) -> anyhow::Result<ros2_client::Publisher<M>> {
    let t = node.create_topic(&name(topic), message_type_name::<M>(), qos)?;
    Ok(node.create_publisher::<M>(&t, None)?)
}

/// A subscription to `M` on `topic` (published with `qos`), reading with
/// `reader_qos`.
fn subscription<M: perpetua_msgs::RosMessage + 'static>(
    node: &mut Node,
    topic: &str,
    qos: &ros2_client::QosProfile,
    reader_qos: Option<ros2_client::QosProfile>,
) -> anyhow::Result<ros2_client::Subscription<M>> {
    let t = node.create_topic(&name(topic), message_type_name::<M>(), qos)?;
    Ok(node.create_subscription::<M>(&t, reader_qos)?)
}

/// Waits for the next item of `stream` that `wanted` accepts.
async fn next_matching<S: futures::Stream + Unpin>(stream: &mut S, wanted: impl Fn(&S::Item) -> bool) {
    while let Some(item) = stream.next().await {
        if wanted(&item) {
            return;
        }
    }
}

/// Awaits `f` for at most `secs` seconds.
async fn within<T>(secs: u64, what: &str, f: impl Future<Output = T>) -> anyhow::Result<T> {
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .map_err(|_| anyhow!("{what}: nothing in {secs} s"))
}

/// The round trip's topics.
const PING: &str = "/perpetua_bench/ping";
const PONG: &str = "/perpetua_bench/pong";

/// The round trip of a bare ros2-client sample between two participants
/// on `domain`: this one publishes a `/clock`-sized sample on
/// `/perpetua_bench/ping`, an echo on a thread of its own (its own
/// participant and tokio runtime, waiting on the async stream as a node
/// does) publishes it back on `/perpetua_bench/pong`. Two DDS hops. Each
/// ping waits `idle` after the last pong first, if given: a graph's
/// decision comes after its processes slept, which costs a hop more.
pub fn round_trip(domain: u16, samples: usize, idle: Option<Duration>) -> anyhow::Result<Latencies> {
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let echo = std::thread::spawn(move || -> anyhow::Result<()> {
        let mut node = bench_node(domain, "perpetua_bench_echo")?;
        let ping = subscription::<Clock>(&mut node, PING, &stream_qos(10), None)?;
        let pong = publisher::<Clock>(&mut node, PONG, &stream_qos(10))?;
        runtime::block_on(async {
            let mut pings = ping.async_stream().boxed_local();
            tokio::pin!(stop_rx);
            loop {
                tokio::select! {
                    _ = &mut stop_rx => return Ok(()),
                    Some(sample) = pings.next() => {
                        let (c, _) = sample.map_err(|e| anyhow!("reading a ping: {e:?}"))?;
                        pong.publish(c).map_err(|e| anyhow!("publishing a pong: {e:?}"))?;
                    }
                }
            }
        })?
    });
    let mut node = bench_node(domain, "perpetua_bench")?;
    let ping = publisher::<Clock>(&mut node, PING, &stream_qos(10))?;
    let pong = subscription::<Clock>(&mut node, PONG, &stream_qos(10), None)?;
    let result = runtime::block_on(async {
        let mut pongs = pong.async_stream().boxed_local();
        // Warm up: ping until an answer comes (discovery), then drain.
        within(30, "the echo's first answer", async {
            loop {
                ping.publish(Clock { clock: time(0.0) }).map_err(|e| anyhow!("{e:?}"))?;
                if tokio::time::timeout(Duration::from_millis(100), pongs.next()).await.is_ok() {
                    return anyhow::Ok(());
                }
            }
        })
        .await??;
        while tokio::time::timeout(Duration::from_millis(200), pongs.next()).await.is_ok() {}
        let mut latencies = Vec::with_capacity(samples);
        for k in 1..=samples {
            let stamp = time(k as f64 * 1e-3);
            if let Some(idle) = idle {
                tokio::time::sleep(idle).await;
            }
            let start = Instant::now();
            ping.publish(Clock { clock: stamp.clone() }).map_err(|e| anyhow!("{e:?}"))?;
            let echoed =
                |s: &ros2_client::ReadResult<(Clock, _)>| s.as_ref().is_ok_and(|(c, _)| c.clock == stamp);
            within(5, "a pong", next_matching(&mut pongs, echoed)).await?;
            latencies.push(start.elapsed().as_secs_f64() * 1e6);
        }
        anyhow::Ok(Latencies::sorted(latencies))
    })?;
    let _ = stop_tx.send(());
    echo.join().map_err(|_| anyhow!("the echo thread panicked"))??;
    result
}

/// With a physics node following this participant's `/clock` and an
/// action server publishing every tick's state, on `domain`: for each of
/// `samples` ticks, publishes a new setpoint for UAV 0 and the tick's
/// clock, and measures the wall time until UAV 0's state for that tick
/// arrives (clock -> physics -> pose -> action server -> state: three
/// processes, three DDS hops).
pub fn setpoint_to_state(domain: u16, dt: f64, samples: usize) -> anyhow::Result<Latencies> {
    let mut node = bench_node(domain, "perpetua_bench")?;
    let clock = publisher::<Clock>(&mut node, "/clock", &stream_qos(10))?;
    let setpoint = publisher::<PointStamped>(&mut node, "/uav_0/setpoint", &latched_qos(1))?;
    let states = subscription::<UavStateMsg>(&mut node, "/uav_0", &latched_qos(1), Some(stream_qos(100)))?;
    runtime::block_on(async {
        let mut states = states.async_stream().boxed_local();
        // Is `sample` the state of the tick at `t`?
        let of_tick = |sample: &ros2_client::ReadResult<(UavStateMsg, _)>, t: f64| {
            sample.as_ref().is_ok_and(|(s, _)| (seconds(&s.header.stamp) - t).abs() < dt / 4.0)
        };
        // Warm up: tick until a tick goes all the way round.
        let mut tick = 1u64;
        within(30, "a state from the physics and the action server", async {
            loop {
                let t = tick as f64 * dt;
                clock.publish(Clock { clock: time(t) }).map_err(|e| anyhow!("{e:?}"))?;
                let back = next_matching(&mut states, |s| of_tick(s, t));
                if tokio::time::timeout(Duration::from_millis(200), back).await.is_ok() {
                    return anyhow::Ok(());
                }
            }
        })
        .await??;
        let mut latencies = Vec::with_capacity(samples);
        for k in 0..samples {
            tick += 1;
            let t_sim = tick as f64 * dt;
            let target = if k % 2 == 0 {
                Point { x: -1.0, y: 1.0, z: 2.0 }
            } else {
                Point { x: -2.0, y: 1.0, z: 2.0 }
            };
            let start = Instant::now();
            setpoint
                .publish(PointStamped { header: header(t_sim), point: target })
                .map_err(|e| anyhow!("{e:?}"))?;
            clock.publish(Clock { clock: time(t_sim) }).map_err(|e| anyhow!("{e:?}"))?;
            within(
                5,
                &format!("the state of tick {tick}"),
                next_matching(&mut states, |s| of_tick(s, t_sim)),
            )
            .await?;
            latencies.push(start.elapsed().as_secs_f64() * 1e6);
        }
        anyhow::Ok(Latencies::sorted(latencies))
    })?
}

/// The CPU time (user + system) process `pid` has used, from /proc.
pub fn cpu_time(pid: u32) -> anyhow::Result<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .with_context(|| format!("reading /proc/{pid}/stat"))?;
    // The fields after the command name (which may hold spaces), from
    // field 3 on: utime and stime are fields 14 and 15, in clock ticks.
    let rest =
        stat.rsplit_once(')').map(|(_, r)| r).ok_or_else(|| anyhow!("/proc/{pid}/stat: no command name"))?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| -> anyhow::Result<u64> {
        fields.get(i - 3).and_then(|f| f.parse().ok()).ok_or_else(|| anyhow!("/proc/{pid}/stat: field {i}"))
    };
    // /proc counts in USER_HZ, which Linux fixes at 100 whatever the
    // kernel's own tick rate.
    Ok(Duration::from_secs_f64((ticks(14)? + ticks(15)?) as f64 / 100.0))
}
