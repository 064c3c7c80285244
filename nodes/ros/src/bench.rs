//! Measurements of the graph over DDS for `perpetua bench --dds`: the
//! latency from a setpoint to the state update it causes, through the
//! physics and the action server processes.

use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use perpetua_msgs::geometry_msgs::msg::{Point, PointStamped};
use perpetua_msgs::perpetua_msgs::msg::UavState as UavStateMsg;
use perpetua_msgs::ros2::message_type_name;
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{Context, Name, NodeName, NodeOptions};

use crate::graph::{header, latched_qos, seconds, stream_qos, time};

/// Latencies in microseconds, sorted.
pub struct Latencies(pub Vec<f64>);

impl Latencies {
    /// The q-quantile (0..=1).
    pub fn quantile(&self, q: f64) -> f64 {
        let i = ((self.0.len() - 1) as f64 * q).round() as usize;
        self.0[i]
    }
}

/// With a physics node following this participant's `/clock` and an
/// action server publishing every tick's state, on `domain`: for each of
/// `samples` ticks, publishes a new setpoint for UAV 0 and the tick's
/// clock, and measures the wall time until UAV 0's state for that tick
/// arrives (clock -> physics -> pose -> action server -> state: three
/// processes, three DDS hops).
pub fn setpoint_to_state(domain: u16, dt: f64, samples: usize) -> anyhow::Result<Latencies> {
    let dp = DomainParticipantBuilder::new(domain).with_only_networks([Ipv4Addr::LOCALHOST]).build()?;
    let context = Context::from_domain_participant(dp)?;
    let mut node =
        context.new_node(NodeName::new("/", "perpetua_bench").expect("valid"), NodeOptions::new())?;
    let name = |n: &str| Name::parse(n).expect("valid");
    let t = node.create_topic(&name("/clock"), message_type_name::<Clock>(), &stream_qos(10))?;
    let clock = node.create_publisher::<Clock>(&t, None)?;
    let t =
        node.create_topic(&name("/uav_0/setpoint"), message_type_name::<PointStamped>(), &latched_qos(1))?;
    let setpoint = node.create_publisher::<PointStamped>(&t, None)?;
    let t = node.create_topic(&name("/uav_0"), message_type_name::<UavStateMsg>(), &latched_qos(1))?;
    let states = node.create_subscription::<UavStateMsg>(&t, Some(stream_qos(100)))?;

    // Warm up: wait until a tick goes all the way round.
    let mut tick = 1u64;
    let deadline = Instant::now() + Duration::from_secs(30);
    'warm: loop {
        clock.publish(Clock { clock: time(tick as f64 * dt) }).map_err(|e| anyhow!("{e:?}"))?;
        let until = Instant::now() + Duration::from_millis(200);
        while Instant::now() < until {
            if let Ok(Some((s, _))) = states.take() {
                if (seconds(&s.header.stamp) - tick as f64 * dt).abs() < dt / 4.0 {
                    break 'warm;
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        if Instant::now() > deadline {
            return Err(anyhow!("no state came back from the physics and the action server in 30 s"));
        }
    }
    let mut latencies = Vec::with_capacity(samples);
    for k in 0..samples {
        tick += 1;
        let t_sim = tick as f64 * dt;
        let target =
            if k % 2 == 0 { Point { x: -1.0, y: 1.0, z: 2.0 } } else { Point { x: -2.0, y: 1.0, z: 2.0 } };
        let start = Instant::now();
        setpoint
            .publish(PointStamped { header: header(t_sim), point: target })
            .map_err(|e| anyhow!("{e:?}"))?;
        clock.publish(Clock { clock: time(t_sim) }).map_err(|e| anyhow!("{e:?}"))?;
        let give_up = start + Duration::from_secs(5);
        loop {
            match states.take().context("reading a state")? {
                Some((s, _)) if (seconds(&s.header.stamp) - t_sim).abs() < dt / 4.0 => break,
                Some(_) => {}
                None if Instant::now() > give_up => {
                    return Err(anyhow!("tick {tick} did not come back in 5 s"))
                }
                None => std::hint::spin_loop(),
            }
        }
        latencies.push(start.elapsed().as_secs_f64() * 1e6);
    }
    latencies.sort_by(f64::total_cmp);
    Ok(Latencies(latencies))
}
