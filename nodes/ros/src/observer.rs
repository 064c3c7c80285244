//! Watching an episode from outside the graph, as a ROS 2 tool would: a
//! participant that subscribes to the telemetry, reward and state topics
//! and rebuilds the episode's metrics (docs/metrics.md) from them, so that
//! `perpetua experiment --engine dds` writes the same outputs as the
//! in-process engine.

use std::net::Ipv4Addr;

use anyhow::Context as _;
use perpetua_agent::ActionSource;
use perpetua_engine::{Config, DecisionRecord, EpisodeMetrics, EpisodeResult, EpisodeSpec};
use perpetua_msgs::geometry_msgs::msg::PointStamped;
use perpetua_msgs::perpetua_msgs::msg::{LearningTelemetry, RewardCollected, UavState as UavStateMsg};
use perpetua_msgs::ros2::message_type_name;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History};
use ros2_client::{Context, Name, NodeName, NodeOptions, QosProfile, Subscription};

use crate::graph::{reward_topic, seconds, state_topic, uav_topic};
use crate::wait::Events;

fn keep_all() -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 100_000 })
}

/// A keep-all subscription to topic `/{name}`.
fn subscription<M: perpetua_msgs::RosMessage + 'static>(
    node: &mut ros2_client::Node,
    name: &str,
) -> anyhow::Result<Subscription<M>> {
    let qos = keep_all();
    let name = Name::parse(&format!("/{name}")).expect("a valid name");
    let topic = node.create_topic(&name, message_type_name::<M>(), &qos)?;
    Ok(node.create_subscription(&topic, Some(qos))?)
}

/// A participant collecting one episode's topics.
pub struct EpisodeWatcher {
    _node: ros2_client::Node,
    telemetry: Vec<Subscription<LearningTelemetry>>,
    rewards: Vec<Subscription<RewardCollected>>,
    states: Vec<Subscription<UavStateMsg>>,
    setpoints: Vec<Subscription<PointStamped>>,
    seen_telemetry: Vec<Vec<LearningTelemetry>>,
    seen_rewards: Vec<Vec<RewardCollected>>,
    /// (stamp, collisions) of each UAV's states.
    seen_collisions: Vec<Vec<(f64, u32)>>,
    /// The stamps of each UAV's setpoints: when its moves started.
    seen_setpoints: Vec<Vec<f64>>,
    first_state: Option<std::time::Instant>,
    /// Woken by samples on any of the subscriptions.
    events: Events,
}

/// The tokens of the watcher's subscriptions in its [`Events`]: above any
/// a caller gives its children.
pub const SAMPLE_TOKENS: usize = 1 << 20;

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
        let (mut telemetry, mut rewards, mut states, mut setpoints) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for uav in 0..uavs {
            telemetry.push(subscription(&mut node, &uav_topic(uav, "telemetry"))?);
            rewards.push(subscription(&mut node, &reward_topic(uav))?);
            states.push(subscription(&mut node, &state_topic(uav))?);
            setpoints.push(subscription(&mut node, &uav_topic(uav, "setpoint"))?);
        }
        let events = Events::new().context("creating the watcher's poll")?;
        let subscriptions = telemetry
            .iter_mut()
            .map(|s| s as &mut dyn mio::event::Source)
            .chain(rewards.iter_mut().map(|s| s as &mut dyn mio::event::Source))
            .chain(states.iter_mut().map(|s| s as &mut dyn mio::event::Source))
            .chain(setpoints.iter_mut().map(|s| s as &mut dyn mio::event::Source));
        for (k, s) in subscriptions.enumerate() {
            events.watch(s, SAMPLE_TOKENS + k).context("watching the episode's topics")?;
        }
        Ok(Self {
            events,
            _node: node,
            telemetry,
            rewards,
            states,
            setpoints,
            seen_telemetry: vec![Vec::new(); uavs],
            seen_rewards: vec![Vec::new(); uavs],
            seen_collisions: vec![Vec::new(); uavs],
            seen_setpoints: vec![Vec::new(); uavs],
            first_state: None,
        })
    }

    /// Takes what has arrived; call often, readers' caches are finite.
    pub fn poll(&mut self) -> bool {
        let mut any = false;
        for u in 0..self.telemetry.len() {
            // A controller restarted from its checkpoint may publish a
            // decision's telemetry again, and a restarted action server a
            // pop's message: each is counted once, by its number.
            while let Ok(Some((m, _))) = self.telemetry[u].take() {
                if self.seen_telemetry[u].last().is_none_or(|l| m.decisions > l.decisions) {
                    self.seen_telemetry[u].push(m);
                }
                any = true;
            }
            while let Ok(Some((m, _))) = self.rewards[u].take() {
                if self.seen_rewards[u].last().is_none_or(|l| m.total > l.total) {
                    self.seen_rewards[u].push(m);
                }
                any = true;
            }
            while let Ok(Some((m, _))) = self.states[u].take() {
                self.first_state.get_or_insert_with(std::time::Instant::now);
                self.seen_collisions[u].push((seconds(&m.header.stamp), m.collisions));
                any = true;
            }
            while let Ok(Some((m, _))) = self.setpoints[u].take() {
                self.seen_setpoints[u].push(seconds(&m.header.stamp));
                any = true;
            }
        }
        any
    }

    /// When the first state of the episode was taken (the graph's first
    /// tick, give or take a poll): where a measure of its wall time starts.
    pub fn first_state(&self) -> Option<std::time::Instant> {
        self.first_state
    }

    /// The poll the subscriptions wake (tokens from [`SAMPLE_TOKENS`]), for
    /// a caller to add what else it waits for.
    pub fn events(&mut self) -> &mut Events {
        &mut self.events
    }

    /// Takes samples as they come until nothing new has come for `quiet`,
    /// or `limit` has passed, or a stop is requested: the end of an
    /// episode's messages, still on their way when the physics stops.
    pub fn drain(&mut self, quiet: std::time::Duration, limit: std::time::Duration) -> std::io::Result<()> {
        let start = std::time::Instant::now();
        let mut last = start;
        loop {
            if self.poll() {
                last = std::time::Instant::now();
            }
            let deadline = (last + quiet).min(start + limit);
            if std::time::Instant::now() >= deadline {
                return Ok(());
            }
            if self.events.wait(Some(deadline))?.contains(&crate::wait::STOP) {
                return Ok(());
            }
        }
    }

    /// Decisions seen so far, per UAV.
    pub fn decisions(&self) -> Vec<usize> {
        self.seen_telemetry.iter().map(Vec::len).collect()
    }

    /// Each decision's delay, simulated s: from the time it was made for
    /// (its telemetry's stamp: the end of the move before it, or the
    /// start) to the start of the move it chose (its setpoint's stamp, the
    /// action server's time when it accepted the goal). The in-process
    /// engine and lockstep start every move at the tick its decision was
    /// made for: 0. With a real-time factor the clock runs on meanwhile,
    /// through the result, the goal and the setpoint. A decision whose
    /// move has not been seen starting is left out.
    pub fn decision_delays(&self) -> Vec<f64> {
        let made_for =
            |d: &Vec<LearningTelemetry>| d.iter().map(|m| seconds(&m.header.stamp)).collect::<Vec<_>>();
        self.seen_telemetry
            .iter()
            .zip(&self.seen_setpoints)
            .flat_map(|(decisions, starts)| delays(&made_for(decisions), starts))
            .collect()
    }

    /// The episode's metrics, rebuilt with the in-process engine's own
    /// code ([`EpisodeMetrics`]): the events seen are replayed in the order
    /// of their stamps, tick by tick, and sampled at the end of each tick.
    /// Off-target pops and failed moves are not on any topic: they are 0.
    pub fn result(&self, config: &Config, spec: EpisodeSpec) -> EpisodeResult {
        let uavs = self.telemetry.len();
        // (stamp, UAV, event); the order within a tick does not matter: the
        // metrics are sampled at its end.
        let mut events: Vec<(f64, usize, Event)> = Vec::new();
        for u in 0..uavs {
            for m in &self.seen_telemetry[u] {
                let source = match m.source.as_str() {
                    "random" => ActionSource::Random,
                    "planner" => ActionSource::Planner,
                    _ => ActionSource::Optimal,
                };
                let record = DecisionRecord {
                    source,
                    no_plan: m.no_plan,
                    eps: m.eps,
                    cumulative_reward: m.cumulative_reward,
                    states_visited: m.states_visited as usize,
                    decisions: m.decisions,
                };
                events.push((seconds(&m.header.stamp), u, Event::Decision(record)));
            }
            for r in &self.seen_rewards[u] {
                events.push((seconds(&r.header.stamp), u, Event::Pop));
            }
            for &(t, c) in &self.seen_collisions[u] {
                events.push((t, u, Event::Collisions(c)));
            }
        }
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut metrics = EpisodeMetrics::new(config, spec.algorithm, uavs);
        let dt = config.physics.dt;
        let ticks = (config.duration_s / dt).round() as u64;
        let mut next = events.iter().peekable();
        for k in 0..=ticks {
            let t = k as f64 * dt;
            while let Some((_, u, e)) = next.next_if(|e| e.0 <= t + dt / 4.0) {
                match e {
                    Event::Decision(d) => metrics.on_decision(*u, *d),
                    Event::Pop => metrics.on_pop(*u),
                    Event::Collisions(c) => metrics.on_collisions(*u, *c),
                }
            }
            metrics.end_of_tick(t, k == ticks);
        }
        EpisodeResult { spec, samples: metrics.into_samples(), off_target_pops: 0, failed_moves: 0 }
    }
}

/// One UAV's decisions' delays: each decision, made for time `made_for`,
/// against the first move start in `starts` at or after it (both in
/// order); a decision with none is left out. Stamps are whole ticks, so a
/// start at the same tick is no later.
fn delays(made_for: &[f64], starts: &[f64]) -> Vec<f64> {
    let mut next = starts.iter().peekable();
    made_for
        .iter()
        .filter_map(|&t| {
            while next.next_if(|&&s| s < t - 1e-6).is_some() {}
            next.peek().map(|&&s| s - t)
        })
        .collect()
}

/// An event of the topics, for the metrics.
#[derive(Debug, Clone, Copy)]
enum Event {
    Decision(DecisionRecord),
    Pop,
    Collisions(u32),
}

#[cfg(test)]
mod tests {
    use super::delays;

    #[test]
    fn a_decision_is_paired_with_the_first_move_start_at_or_after_it() {
        // Lockstep: every move starts at its decision's tick.
        assert_eq!(delays(&[0.0, 2.0, 4.5], &[0.0, 2.0, 4.5]), [0.0, 0.0, 0.0]);
        // A real-time factor: the starts come a few ticks late; a start
        // stamped a hair before its tick still counts as that tick; the
        // last decision's move was not seen starting.
        let d = delays(&[0.0, 2.0, 4.5, 7.0], &[0.04, 2.0 - 1e-9, 4.56]);
        assert_eq!(d.len(), 3);
        assert!((d[0] - 0.04).abs() < 1e-12 && d[1].abs() < 1e-6 && (d[2] - 0.06).abs() < 1e-12, "{d:?}");
        // Starts before the first decision (a restarted watcher) are passed over.
        assert_eq!(delays(&[3.0], &[1.0, 3.0]), [0.0]);
    }
}
