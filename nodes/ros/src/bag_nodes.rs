//! `perpetua record` and `perpetua replay`: the graph's topics to and from
//! rosbag2 MCAP bags over DDS. The recorder subscribes to every topic of
//! the graph with the QoS its publishers offer (deep readers, so nothing
//! is dropped), stamps each message with its receive time as rosbag2 does,
//! flushes a chunk every second and finishes the bag on SIGINT or SIGTERM.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context as _};
use perpetua_graph::bag::{self, BagClock, BagSummary, BagWriter, TopicSpec};
use perpetua_graph::recorder::graph_topics;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, PoseStamped};
use perpetua_msgs::perpetua_msgs::msg::{Bubbles, LearningTelemetry, RewardCollected, UavState};
use perpetua_msgs::ros2::message_type_name;
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_msgs::visualization_msgs::msg::MarkerArray;
use perpetua_msgs::{from_cdr, to_cdr, RosMessage};
use ros2_client::qos::{Durability, History};
use ros2_client::{Name, Node, NodeName, NodeOptions, QosProfile};

use crate::graph::time;
use crate::wait::Events;

fn qos_of(t: &TopicSpec, reader: bool) -> QosProfile {
    let durability = if t.qos.transient_local { Durability::TransientLocal } else { Durability::Volatile };
    let depth = if reader { 100_000 } else { t.qos.depth as usize };
    QosProfile::publisher_default().durability(durability).history(History::KeepLast { depth })
}

/// A subscription that hands back CDR payloads whatever its type.
trait RawReader {
    fn take_payload(&self) -> Option<Result<Vec<u8>, String>>;
    /// What wakes a wait when samples come.
    fn source(&mut self) -> &mut dyn mio::event::Source;
}

impl<M: RosMessage + 'static> RawReader for ros2_client::Subscription<M> {
    fn take_payload(&self) -> Option<Result<Vec<u8>, String>> {
        match self.take() {
            Ok(Some((m, _))) => Some(to_cdr(&m).map_err(|e| e.to_string())),
            Ok(None) => None,
            Err(e) => Some(Err(format!("{e:?}"))),
        }
    }

    fn source(&mut self) -> &mut dyn mio::event::Source {
        self
    }
}

/// A publisher that takes CDR payloads whatever its type.
trait RawWriter {
    fn publish_payload(&self, payload: &[u8]) -> Result<(), String>;
    /// Waits, at most `max_wait`, until every reliable reader has
    /// acknowledged what was written.
    fn acknowledged(&self, max_wait: Duration) -> bool;
}

impl<M: RosMessage + 'static> RawWriter for ros2_client::Publisher<M> {
    fn publish_payload(&self, payload: &[u8]) -> Result<(), String> {
        let m = from_cdr::<M>(payload).map_err(|e| e.to_string())?;
        self.publish(m).map_err(|e| format!("{e:?}"))
    }

    fn acknowledged(&self, max_wait: Duration) -> bool {
        matches!(self.wait_for_acknowledgments(max_wait), Ok(true))
    }
}

/// The environment variable naming the file descriptor on which `record`
/// says it is ready (its readers exist): `perpetua launch` waits for it
/// before it starts the nodes.
pub const READY_FD_ENV: &str = "PERPETUA_READY_FD";

/// Says "ready" on the descriptor [`READY_FD_ENV`] names, if any, and
/// closes it.
fn announce_ready() {
    let Some(fd) = std::env::var(READY_FD_ENV).ok().and_then(|v| v.parse::<i32>().ok()) else { return };
    std::env::remove_var(READY_FD_ENV);
    // Only a pipe is written to and closed: a stale number in the
    // environment must not close a socket or a file of this process.
    // SAFETY: fstat fills `stat` for an open descriptor, or fails.
    let mut stat: libc::stat = unsafe { std::mem::zeroed() };
    if fd < 3 || unsafe { libc::fstat(fd, &mut stat) } != 0 || stat.st_mode & libc::S_IFMT != libc::S_IFIFO {
        return;
    }
    use std::io::Write as _;
    use std::os::fd::FromRawFd as _;
    // SAFETY: the descriptor is an open pipe given to this process for this
    // line (launch's), and is closed here once.
    let mut ready = unsafe { std::fs::File::from_raw_fd(fd) };
    let _ = ready.write_all(b"ready\n");
}

/// How long the recorder goes on taking what is still on its way after a
/// stop: until nothing came for [`DRAIN_QUIET`], at most [`DRAIN_LIMIT`].
const DRAIN_QUIET: Duration = Duration::from_millis(200);
const DRAIN_LIMIT: Duration = Duration::from_secs(1);

/// `$make!(Type)` for the graph's message type named `$name`, else `$other`:
/// the one list of the types a bag of the graph holds.
macro_rules! with_graph_type {
    ($name:expr, $make:ident, $other:expr) => {
        match $name {
            n if n == Clock::TYPE_NAME => $make!(Clock),
            n if n == PoseStamped::TYPE_NAME => $make!(PoseStamped),
            n if n == PointStamped::TYPE_NAME => $make!(PointStamped),
            n if n == UavState::TYPE_NAME => $make!(UavState),
            n if n == RewardCollected::TYPE_NAME => $make!(RewardCollected),
            n if n == Bubbles::TYPE_NAME => $make!(Bubbles),
            n if n == MarkerArray::TYPE_NAME => $make!(MarkerArray),
            n if n == LearningTelemetry::TYPE_NAME => $make!(LearningTelemetry),
            _ => $other,
        }
    };
}

fn node(name: &str) -> anyhow::Result<Node> {
    let context = crate::runtime::context()?;
    Ok(context.new_node(NodeName::new("/", name).expect("a valid name"), NodeOptions::new())?)
}

/// Records the graph's topics for `uavs` UAVs into the new bag `dir` until
/// `stop` is set, then finishes the bag.
pub fn record(
    dir: &Path,
    uavs: usize,
    topics: Option<&[String]>,
    stop: &AtomicBool,
) -> anyhow::Result<BagSummary> {
    let mut specs = graph_topics(uavs);
    if let Some(only) = topics {
        specs.retain(|t| only.contains(&t.name));
        if specs.is_empty() {
            return Err(anyhow!("none of the topics {only:?} is a topic of the graph"));
        }
    }
    let mut node = node("perpetua_record")?;
    let mut readers: Vec<Box<dyn RawReader>> = Vec::new();
    for t in &specs {
        let name = Name::parse(&t.name).map_err(|e| anyhow!("{e:?}"))?;
        let qos = qos_of(t, true);
        macro_rules! sub {
            ($ty:ty) => {{
                let topic = node.create_topic(&name, message_type_name::<$ty>(), &qos)?;
                Box::new(node.create_subscription::<$ty>(&topic, Some(qos.clone()))?) as Box<dyn RawReader>
            }};
        }
        let reader = with_graph_type!(
            t.type_name.as_str(),
            sub,
            return Err(anyhow!("no reader for type {}", t.type_name))
        );
        readers.push(reader);
    }
    let mut writer = BagWriter::create(dir, specs.clone(), Some(BagClock::Received))?;
    let mut events = Events::new().context("creating the recorder's poll")?;
    for (k, r) in readers.iter_mut().enumerate() {
        events.watch(r.source(), k).context("watching the graph's topics")?;
    }
    announce_ready();
    let mut warned = 0;
    // Until a stop, then until what is still on its way has come.
    let mut draining: Option<(Instant, Instant)> = None;
    loop {
        let mut idle = true;
        for (i, r) in readers.iter().enumerate() {
            while let Some(payload) = r.take_payload() {
                idle = false;
                match payload {
                    Ok(p) => {
                        let now =
                            SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
                        writer.write(i, now, &p)?;
                    }
                    Err(e) => {
                        if warned < 10 {
                            eprintln!(
                                "[Warn] [/perpetua_record]: dropped a malformed sample on {}: {e}",
                                specs[i].name
                            );
                            warned += 1;
                        }
                        break;
                    }
                }
            }
        }
        let now = Instant::now();
        if draining.is_none() && stop.load(Ordering::SeqCst) {
            draining = Some((now + DRAIN_LIMIT, now));
        }
        match &mut draining {
            None => {
                if idle {
                    events.wait(None)?;
                }
            }
            Some((limit, last)) => {
                if !idle {
                    *last = now;
                }
                let deadline = (*last + DRAIN_QUIET).min(*limit);
                if now >= deadline {
                    break;
                }
                if idle {
                    events.wait_while_stopping(deadline)?;
                }
            }
        }
    }
    Ok(writer.finish()?)
}

/// Publishes a bag's messages onto DDS with their original timing scaled
/// by `rate` (2.0: twice as fast), only `topics` if given; with `clock`,
/// also `/clock` from the bag's times when the bag has none of its own.
pub fn replay(bag_dir: &Path, rate: f64, topics: Option<&[String]>, clock: bool) -> anyhow::Result<usize> {
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(anyhow!("--rate {rate} must be a positive number"));
    }
    let contents = bag::read(bag_dir).with_context(|| format!("reading {}", bag_dir.display()))?;
    let mut node = node("perpetua_replay")?;
    let specs =
        graph_topics(contents.topics.iter().filter(|t| t.name.ends_with("/telemetry")).count().max(1));
    let mut writers: BTreeMap<usize, Box<dyn RawWriter>> = BTreeMap::new();
    for (i, t) in contents.topics.iter().enumerate() {
        if topics.is_some_and(|only| !only.contains(&t.name)) {
            continue;
        }
        let spec = specs.iter().find(|s| s.name == t.name).cloned().unwrap_or(TopicSpec {
            name: t.name.clone(),
            type_name: t.type_name.clone(),
            schema: String::new(),
            qos: perpetua_graph::bag::Qos { transient_local: false, depth: 10 },
        });
        let name = Name::parse(&t.name).map_err(|e| anyhow!("{e:?}"))?;
        let qos = qos_of(&spec, false);
        macro_rules! publ {
            ($ty:ty) => {{
                let topic = node.create_topic(&name, message_type_name::<$ty>(), &qos)?;
                Box::new(node.create_publisher::<$ty>(&topic, Some(qos.clone()))?) as Box<dyn RawWriter>
            }};
        }
        let w = with_graph_type!(t.type_name.as_str(), publ, {
            eprintln!("replay: skipping {} of type {}, which perpetua does not know", t.name, t.type_name);
            continue;
        });
        writers.insert(i, w);
    }
    let own_clock = clock && !contents.topics.iter().any(|t| t.name == "/clock");
    let clock_pub = if own_clock {
        let qos = QosProfile::publisher_default()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10 });
        let topic =
            node.create_topic(&Name::parse("/clock").expect("valid"), message_type_name::<Clock>(), &qos)?;
        Some(node.create_publisher::<Clock>(&topic, Some(qos))?)
    } else {
        None
    };
    // Subscribers discover and match this participant before the first
    // message (as ros2 bag play's --delay would): a writer's own match says
    // nothing of the reader's side, so the wait is a deadline (Ctrl-C ends
    // it, and the replay).
    let mut events = Events::new().context("creating the replay's poll")?;
    if !events.until(Instant::now() + DISCOVERY_WAIT)? {
        return Ok(0);
    }
    let mut messages = contents.messages.clone();
    messages.sort_by_key(|m| m.1);
    let t0 = messages.first().map_or(0, |m| m.1);
    let start = Instant::now();
    let mut sent = 0;
    // A bag's times are the file's word: a jump longer than any the graph
    // makes (a log time of 2^63 - 1, or of 0 in a wall-clock bag) would be
    // slept through for years. It is reported and skipped.
    let (mut last, mut skipped) = (t0, 0u64);
    for (topic, t, payload) in &messages {
        if t - last > MAX_REPLAY_JUMP_NS {
            eprintln!(
                "replay: the bag's time jumps {:.3} s, from {} to {} ns; the jump is skipped",
                (t - last) as f64 * 1e-9,
                last,
                t
            );
            skipped += t - last;
        }
        last = *t;
        let Some(w) = writers.get(topic) else { continue };
        let due = Duration::from_nanos(((t - t0 - skipped) as f64 / rate) as u64);
        if !events.until(start + due)? {
            eprintln!("replay: stopped");
            break;
        }
        if let Some(c) = &clock_pub {
            let _ = c.publish(Clock { clock: time(*t as f64 * 1e-9) });
        }
        w.publish_payload(payload)
            .map_err(|e| anyhow!("publishing on {}: {e}", contents.topics[*topic].name))?;
        sent += 1;
    }
    // Reliable, partly transient-local writers: the last samples are
    // acknowledged, and late readers get the latched ones, until LINGER
    // has passed (or Ctrl-C).
    let linger = Instant::now() + LINGER;
    for w in writers.values() {
        w.acknowledged(linger.saturating_duration_since(Instant::now()));
    }
    events.until(linger)?;
    Ok(sent)
}

/// How long replay waits for subscribers to match before its first message,
/// and stays after its last.
const DISCOVERY_WAIT: Duration = Duration::from_secs(2);
const LINGER: Duration = Duration::from_secs(2);

/// The longest time between two messages that replay waits through (at
/// rate 1): the graph publishes every tick, and an episode lasts minutes.
pub const MAX_REPLAY_JUMP_NS: u64 = 60_000_000_000;

/// The flag SIGINT and SIGTERM set (and every wait of [`crate::wait`] they
/// end).
pub fn stop_on_signals() -> anyhow::Result<&'static AtomicBool> {
    crate::wait::stop_on_signals()
}
