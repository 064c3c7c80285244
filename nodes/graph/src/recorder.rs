//! The in-process engine's episodes as bags: the same topics, types,
//! schemas and sim-time stamps as the DDS graph publishes (SPEC section
//! 6), at the same rates.

use std::path::Path;

use nalgebra::Point3;
use perpetua_agent::{Algorithm, Decision, Telemetry};
use perpetua_engine::EpisodeObserver;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, Pose, PoseStamped, Quaternion};
use perpetua_msgs::perpetua_msgs::msg::{
    Bubbles, LearningTelemetry, RewardCollected, UavState as UavStateMsg,
};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_msgs::visualization_msgs::msg::MarkerArray;
use perpetua_world::{ActionServer, Grid, LawsOutcome, StateSpace};

use crate::bag::{BagError, BagSummary, BagWriter, Qos, TopicSpec};
use crate::messages::{
    bubbles, header, markers, point, reward_message, reward_topic, state_topic, state_update,
    telemetry_message, time, uav_topic, PublishSchedule, EVENT_DEPTH, STATE_PERIOD_S,
};

const STREAM: Qos = Qos { transient_local: false, depth: 10 };
const LATCHED: Qos = Qos { transient_local: true, depth: 1 };
const EVENTS: Qos = Qos { transient_local: true, depth: EVENT_DEPTH as u32 };

/// The graph's topics for `uavs` UAVs, in the recorder's topic order:
/// clock, markers, bubbles, then per UAV pose, setpoint, state, reward,
/// telemetry.
pub fn graph_topics(uavs: usize) -> Vec<TopicSpec> {
    let mut t = vec![
        TopicSpec::of::<Clock>("/clock", STREAM),
        TopicSpec::of::<MarkerArray>("/markers", LATCHED),
        TopicSpec::of::<Bubbles>("/bubbles", LATCHED),
    ];
    for u in 0..uavs {
        t.push(TopicSpec::of::<PoseStamped>(format!("/{}", uav_topic(u, "pose")), STREAM));
        t.push(TopicSpec::of::<PointStamped>(format!("/{}", uav_topic(u, "setpoint")), LATCHED));
        t.push(TopicSpec::of::<UavStateMsg>(format!("/{}", state_topic(u)), LATCHED));
        t.push(TopicSpec::of::<RewardCollected>(format!("/{}", reward_topic(u)), EVENTS));
        t.push(TopicSpec::of::<LearningTelemetry>(format!("/{}", uav_topic(u, "telemetry")), EVENTS));
    }
    t
}

/// Records an engine episode into a bag.
pub struct BagRecorder {
    writer: BagWriter,
    space: StateSpace,
    algorithm: Algorithm,
    schedule: PublishSchedule,
    error: Option<BagError>,
}

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

impl BagRecorder {
    /// A recorder writing the bag directory `dir`.
    pub fn create(
        dir: &Path,
        grid: Grid,
        bubbles: usize,
        uavs: usize,
        algorithm: Algorithm,
    ) -> Result<Self, BagError> {
        Ok(Self {
            writer: BagWriter::create(dir, graph_topics(uavs))?,
            space: StateSpace::new(&grid, bubbles).expect("checked by the config loader"),
            algorithm,
            schedule: PublishSchedule::new(uavs, STATE_PERIOD_S),
            error: None,
        })
    }

    fn put<M: perpetua_msgs::RosMessage>(&mut self, topic: usize, t: f64, m: &M) {
        if self.error.is_none() {
            if let Err(e) = self.writer.write_message(topic, ns(t), m) {
                self.error = Some(e);
            }
        }
    }

    /// Finishes the bag; the first write error, if any, is returned here.
    pub fn finish(self) -> Result<BagSummary, BagError> {
        match self.error {
            Some(e) => Err(e),
            None => self.writer.finish(),
        }
    }
}

impl EpisodeObserver for BagRecorder {
    fn on_physics(&mut self, t: f64, positions: &[Point3<f64>]) {
        for (u, p) in positions.iter().enumerate() {
            let pose = PoseStamped {
                header: header(t),
                pose: Pose { position: point(p), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } },
            };
            self.put(3 + 5 * u, t, &pose);
        }
        self.put(0, t, &Clock { clock: time(t) });
    }

    fn on_laws(&mut self, t: f64, positions: &[Point3<f64>], outcome: &LawsOutcome, server: &ActionServer) {
        for pop in &outcome.pops {
            let msg = reward_message(server, pop, t);
            self.put(3 + 5 * pop.uav + 3, t, &msg);
        }
        let changed = !outcome.pops.is_empty() || !outcome.relapses.is_empty();
        if self.schedule.bubbles(t, changed) {
            let m = bubbles(server.world(), t);
            self.put(2, t, &m);
        }
        if self.schedule.markers(t) {
            let m = markers(server.world(), positions, t);
            self.put(1, t, &m);
        }
        for u in 0..positions.len() {
            let msg = state_update(server, &self.space, u, t, positions);
            if let Some(msg) = self.schedule.state(u, msg, t) {
                let msg = msg.clone();
                self.put(3 + 5 * u + 2, t, &msg);
            }
        }
    }

    fn on_decision(
        &mut self,
        t: f64,
        uav: usize,
        decision: &Decision,
        telemetry: &Telemetry,
        state_index: u64,
        setpoint: Point3<f64>,
    ) {
        self.put(3 + 5 * uav + 1, t, &PointStamped { header: header(t), point: point(&setpoint) });
        let m = telemetry_message(uav, self.algorithm, decision, telemetry, t, state_index);
        self.put(3 + 5 * uav + 4, t, &m);
    }
}
