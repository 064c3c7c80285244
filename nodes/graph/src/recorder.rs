//! The in-process engine's episodes as bags: the same topics, types,
//! schemas and sim-time stamps as the DDS graph publishes (docs/graph.md), at the same rates.

use std::path::Path;

use nalgebra::Point3;
use perpetua_agent::{Algorithm, ControllerOutput, ControllerProtocol};
use perpetua_engine::EpisodeObserver;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, PoseStamped};
use perpetua_msgs::perpetua_msgs::msg::{
    Bubbles, LearningTelemetry, RewardCollected, UavState as UavStateMsg,
};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_msgs::visualization_msgs::msg::MarkerArray;
use perpetua_world::{ActionServerProtocol, ServerOutput};

use crate::bag::{BagClock, BagError, BagSummary, BagWriter, Qos, TopicSpec};
use crate::messages::{
    bubbles, header, markers, point, pose_message, published_state_message, reward_message, reward_topic,
    state_topic, telemetry_message, time, uav_topic, EVENT_DEPTH,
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

/// Records an engine episode into a bag: what the nodes would publish,
/// built from the protocols' outputs by the same message builders.
pub struct BagRecorder {
    writer: BagWriter,
    algorithm: Algorithm,
    error: Option<BagError>,
}

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

/// Where a UAV's topics start in [`graph_topics`]' order, and their offsets.
fn uav_topic_index(uav: usize, offset: usize) -> usize {
    3 + 5 * uav + offset
}
const POSE: usize = 0;
const SETPOINT: usize = 1;
const STATE: usize = 2;
const REWARD: usize = 3;
const TELEMETRY: usize = 4;

impl BagRecorder {
    /// A recorder writing the bag directory `dir`.
    pub fn create(dir: &Path, uavs: usize, algorithm: Algorithm) -> Result<Self, BagError> {
        Ok(Self {
            writer: BagWriter::create(dir, graph_topics(uavs), Some(BagClock::Simulated))?,
            algorithm,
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
    fn on_tick(&mut self, t: f64, positions: &[Point3<f64>]) {
        for (u, p) in positions.iter().enumerate() {
            self.put(uav_topic_index(u, POSE), t, &pose_message(p, t));
        }
        self.put(0, t, &Clock { clock: time(t) });
    }

    fn on_server_output(&mut self, output: &ServerOutput, server: &ActionServerProtocol) {
        let t = server.now();
        match output {
            ServerOutput::Setpoint { uav, position } => {
                self.put(
                    uav_topic_index(*uav, SETPOINT),
                    t,
                    &PointStamped { header: header(t), point: point(position) },
                );
            }
            ServerOutput::State { uav } => {
                let m = published_state_message(server, *uav);
                self.put(uav_topic_index(*uav, STATE), t, &m);
            }
            ServerOutput::Reward { pop, total, t: at } => {
                let m = reward_message(server, pop, *total, *at);
                self.put(uav_topic_index(pop.uav, REWARD), t, &m);
            }
            ServerOutput::Bubbles => {
                let m = bubbles(server.core().world(), t);
                self.put(2, t, &m);
            }
            ServerOutput::Markers => {
                let m = markers(server.core().world(), server.positions(), t);
                self.put(1, t, &m);
            }
            _ => {}
        }
    }

    fn on_controller_output(&mut self, output: &ControllerOutput, controller: &ControllerProtocol) {
        if let ControllerOutput::Telemetry { t, decision, state_index, telemetry } = output {
            let uav = controller.uav();
            let m = telemetry_message(uav, self.algorithm, decision, telemetry, *t, *state_index);
            self.put(uav_topic_index(uav, TELEMETRY), *t, &m);
        }
    }
}
