//! Watching an episode from outside the graph, as a ROS 2 tool would: a
//! participant that subscribes to the telemetry, reward and state topics
//! and rebuilds the episode's metrics (SPEC section 4) from them, so that
//! `perpetua experiment --engine dds` writes the same outputs as the
//! in-process engine.

use std::net::Ipv4Addr;

use anyhow::Context as _;
use perpetua_agent::SourceCounts;
use perpetua_engine::{EpisodeResult, EpisodeSpec, Sample, UavSample};
use perpetua_msgs::perpetua_msgs::msg::{LearningTelemetry, RewardCollected, UavState as UavStateMsg};
use perpetua_msgs::ros2::message_type_name;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History};
use ros2_client::{Context, Name, NodeName, NodeOptions, QosProfile, Subscription};

use crate::graph::{reward_topic, seconds, state_topic, uav_topic};

fn keep_all() -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 100_000 })
}

/// A participant collecting one episode's topics.
pub struct EpisodeWatcher {
    _node: ros2_client::Node,
    telemetry: Vec<Subscription<LearningTelemetry>>,
    rewards: Vec<Subscription<RewardCollected>>,
    states: Vec<Subscription<UavStateMsg>>,
    seen_telemetry: Vec<Vec<LearningTelemetry>>,
    seen_rewards: Vec<Vec<RewardCollected>>,
    /// (stamp, collisions) of each UAV's states.
    seen_collisions: Vec<Vec<(f64, u32)>>,
}

impl EpisodeWatcher {
    /// Subscribes, on `domain` over loopback, to the topics of `uavs` UAVs.
    pub fn new(domain: u16, uavs: usize) -> anyhow::Result<Self> {
        let dp = DomainParticipantBuilder::new(domain)
            .with_only_networks([Ipv4Addr::LOCALHOST])
            .build()
            .context("creating the watcher's participant")?;
        let context = Context::from_domain_participant(dp)?;
        let mut node = context.new_node(
            NodeName::new("/", "perpetua_experiment").expect("a valid name"),
            NodeOptions::new().enable_rosout(false).start_parameter_services(false),
        )?;
        let qos = keep_all();
        let name = |n: &str| Name::parse(&format!("/{n}")).expect("a valid name");
        let (mut telemetry, mut rewards, mut states) = (Vec::new(), Vec::new(), Vec::new());
        for uav in 0..uavs {
            let t = node.create_topic(
                &name(&uav_topic(uav, "telemetry")),
                message_type_name::<LearningTelemetry>(),
                &qos,
            )?;
            telemetry.push(node.create_subscription(&t, Some(qos.clone()))?);
            let t =
                node.create_topic(&name(&reward_topic(uav)), message_type_name::<RewardCollected>(), &qos)?;
            rewards.push(node.create_subscription(&t, Some(qos.clone()))?);
            let t = node.create_topic(&name(&state_topic(uav)), message_type_name::<UavStateMsg>(), &qos)?;
            states.push(node.create_subscription(&t, Some(qos.clone()))?);
        }
        Ok(Self {
            _node: node,
            telemetry,
            rewards,
            states,
            seen_telemetry: vec![Vec::new(); uavs],
            seen_rewards: vec![Vec::new(); uavs],
            seen_collisions: vec![Vec::new(); uavs],
        })
    }

    /// Takes what has arrived; call often, readers' caches are finite.
    pub fn poll(&mut self) -> bool {
        let mut any = false;
        for u in 0..self.telemetry.len() {
            while let Ok(Some((m, _))) = self.telemetry[u].take() {
                self.seen_telemetry[u].push(m);
                any = true;
            }
            while let Ok(Some((m, _))) = self.rewards[u].take() {
                self.seen_rewards[u].push(m);
                any = true;
            }
            while let Ok(Some((m, _))) = self.states[u].take() {
                self.seen_collisions[u].push((seconds(&m.header.stamp), m.collisions));
                any = true;
            }
        }
        any
    }

    /// Polls until nothing new has come for `quiet`, or `limit` has
    /// passed: the end of an episode's messages, still on their way when
    /// the physics stops.
    pub fn drain(&mut self, quiet: std::time::Duration, limit: std::time::Duration) {
        let start = std::time::Instant::now();
        let mut last = start;
        while last.elapsed() < quiet && start.elapsed() < limit {
            if self.poll() {
                last = std::time::Instant::now();
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// Decisions seen so far, per UAV.
    pub fn decisions(&self) -> Vec<usize> {
        self.seen_telemetry.iter().map(Vec::len).collect()
    }

    /// The episode's metrics, sampled every `period` from 0 to `duration`.
    /// Off-target pops and failed moves are not on any topic: they are 0.
    pub fn result(&self, spec: EpisodeSpec, duration: f64, period: f64) -> EpisodeResult {
        let uavs = self.telemetry.len();
        let mut times = Vec::new();
        let mut k = 0u64;
        while (k as f64) * period < duration - 1e-9 {
            times.push(k as f64 * period);
            k += 1;
        }
        times.push(duration);
        let samples = times
            .iter()
            .map(|&t| {
                let upto = |stamp: f64| stamp <= t + 1e-6;
                let per_uav: Vec<UavSample> = (0..uavs)
                    .map(|u| {
                        let seen: Vec<&LearningTelemetry> = self.seen_telemetry[u]
                            .iter()
                            .filter(|m| upto(seconds(&m.header.stamp)))
                            .collect();
                        let last = seen.iter().max_by_key(|m| m.decisions);
                        let mut sources = SourceCounts::default();
                        for m in &seen {
                            match m.source.as_str() {
                                "random" => sources.random += 1,
                                "planner" => sources.planner += 1,
                                _ => sources.optimal += 1,
                            }
                            sources.no_plan += u64::from(m.no_plan);
                        }
                        UavSample {
                            cumulative_reward: last.map_or(0.0, |m| m.cumulative_reward),
                            pops: self.seen_rewards[u]
                                .iter()
                                .filter(|r| upto(seconds(&r.header.stamp)))
                                .count() as u32,
                            states_visited: last.map_or(0, |m| m.states_visited as usize),
                            eps: last.map_or(0.0, |m| m.eps),
                            decisions: last.map_or(0, |m| m.decisions),
                            sources,
                        }
                    })
                    .collect();
                let collisions: u64 = (0..uavs)
                    .map(|u| {
                        self.seen_collisions[u]
                            .iter()
                            .filter(|(s, _)| upto(*s))
                            .map(|&(_, c)| u64::from(c))
                            .max()
                            .unwrap_or(0)
                    })
                    .sum::<u64>()
                    / 2;
                Sample { t, collisions, uavs: per_uav }
            })
            .collect();
        EpisodeResult { spec, samples, off_target_pops: 0, failed_moves: 0 }
    }
}
