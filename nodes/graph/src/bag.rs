//! Bags as rosbag2 (Jazzy) writes them: a directory with `metadata.yaml`
//! (version 9) beside `<dir>_0.mcap` (profile `ros2`, ros2msg schemas, CDR
//! payloads, channel QoS metadata, zstd chunks, message indexes). Chunks are
//! flushed at least every second of log time, so a killed recorder loses
//! about a second at most; [`recover`] rewrites a torn file into a
//! complete bag.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::bag_scan;
use perpetua_msgs::RosMessage;

/// Why a bag could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The MCAP layer failed.
    #[error("{path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The error.
        source: mcap::McapError,
    },
    /// The directory is not a bag.
    #[error("{0}")]
    NotABag(String),
}

/// A topic's offered QoS, as the bag records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Transient-local (else volatile); always reliable here.
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
}

impl Qos {
    /// The rosbag2 v9 profile list, as YAML lines indented by `indent`.
    fn yaml(&self, indent: &str) -> String {
        let infinite = "{sec: 9223372036, nsec: 854775807}";
        let durability = if self.transient_local { "transient_local" } else { "volatile" };
        format!(
            "{indent}- history: keep_last\n{indent}  depth: {}\n{indent}  reliability: reliable\n{indent}  durability: {durability}\n\
             {indent}  deadline: {infinite}\n{indent}  lifespan: {infinite}\n{indent}  liveliness: automatic\n\
             {indent}  liveliness_lease_duration: {infinite}\n{indent}  avoid_ros_namespace_conventions: false\n",
            self.depth
        )
    }
}

/// A topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    /// Fully qualified name, e.g. `/uav_0`.
    pub name: String,
    /// ROS type, e.g. `perpetua_msgs/msg/UavState`.
    pub type_name: String,
    /// ros2msg schema text.
    pub schema: String,
    /// Offered QoS.
    pub qos: Qos,
}

impl TopicSpec {
    /// The REP 2011 type hash of its type, as rosbag2 records it (empty for
    /// a type not generated from msgs/ or the standard packages here).
    pub fn type_hash(&self) -> &'static str {
        perpetua_msgs::type_hash(&self.type_name).unwrap_or("")
    }

    /// A topic of message type `M`.
    pub fn of<M: RosMessage>(name: impl Into<String>, qos: Qos) -> Self {
        Self { name: name.into(), type_name: M::TYPE_NAME.to_owned(), schema: M::SCHEMA.to_owned(), qos }
    }
}

/// What a finished bag holds.
#[derive(Debug, Clone, PartialEq)]
pub struct BagSummary {
    /// The bag directory.
    pub dir: PathBuf,
    /// Messages per topic, in topic order.
    pub counts: Vec<u64>,
    /// First and last log time, ns.
    pub span: Option<(u64, u64)>,
}

/// Writes one bag.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    writer: mcap::Writer<BufWriter<File>>,
    topics: Vec<TopicSpec>,
    channels: Vec<u16>,
    counts: Vec<u64>,
    span: Option<(u64, u64)>,
    last_flush: u64,
    sequence: u32,
}

/// Flush a chunk at least this often, in log time: the most a killed
/// recorder loses.
pub const FLUSH_PERIOD_NS: u64 = 1_000_000_000;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BagError + '_ {
    move |source| BagError::Io { path: path.to_owned(), source }
}

fn mcap_err(path: &Path) -> impl FnOnce(mcap::McapError) -> BagError + '_ {
    move |source| BagError::Mcap { path: path.to_owned(), source }
}

/// The clock that stamped a bag's messages, kept in its MCAP file (a
/// metadata record named [`CLOCK_METADATA`]) so that `bag info` can say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagClock {
    /// The episode's simulated time (the in-process engine's bags).
    Simulated,
    /// The recorder's wall clock when each message arrived, as rosbag2
    /// stamps a live recording.
    Received,
}

/// The name of the MCAP metadata record that holds a bag's clock.
pub const CLOCK_METADATA: &str = "perpetua";

impl BagClock {
    /// Its value in the metadata record.
    pub fn name(self) -> &'static str {
        match self {
            BagClock::Simulated => "simulated",
            BagClock::Received => "received",
        }
    }

    /// The clock of a metadata value.
    pub fn from_name(name: &str) -> Option<Self> {
        [BagClock::Simulated, BagClock::Received].into_iter().find(|c| c.name() == name)
    }

    /// What it is, for people.
    pub fn describe(self) -> &'static str {
        match self {
            BagClock::Simulated => "simulated time",
            BagClock::Received => "receive time, wall clock",
        }
    }
}

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist) with `topics`,
    /// saying which clock stamps its messages (`None`: unknown, as for a
    /// bag recovered from one that did not say).
    pub fn create(dir: &Path, topics: Vec<TopicSpec>, clock: Option<BagClock>) -> Result<Self, BagError> {
        if dir.exists() {
            return Err(BagError::NotABag(format!(
                "{} exists already; a bag needs a new directory",
                dir.display()
            )));
        }
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let base = dir.file_name().and_then(|n| n.to_str()).unwrap_or("bag").to_owned();
        let file_name = format!("{base}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io(&path))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library("perpetua")
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(1 << 20));
        let mut writer = options.create(BufWriter::new(file)).map_err(mcap_err(&path))?;
        let mut channels = Vec::new();
        let mut schemas: BTreeMap<String, u16> = BTreeMap::new();
        for t in &topics {
            let schema_id = match schemas.get(&t.type_name) {
                Some(&id) => id,
                None => {
                    let id = writer
                        .add_schema(&t.type_name, "ros2msg", t.schema.as_bytes())
                        .map_err(mcap_err(&path))?;
                    schemas.insert(t.type_name.clone(), id);
                    id
                }
            };
            let metadata = BTreeMap::from([
                ("offered_qos_profiles".to_owned(), t.qos.yaml("").trim_end().to_owned()),
                ("topic_type_hash".to_owned(), t.type_hash().to_owned()),
            ]);
            channels.push(writer.add_channel(schema_id, &t.name, "cdr", &metadata).map_err(mcap_err(&path))?);
        }
        if let Some(clock) = clock {
            let record = mcap::records::Metadata {
                name: CLOCK_METADATA.to_owned(),
                metadata: BTreeMap::from([("clock".to_owned(), clock.name().to_owned())]),
            };
            writer.write_metadata(&record).map_err(mcap_err(&path))?;
        }
        let n = topics.len();
        Ok(Self {
            dir: dir.to_owned(),
            file_name,
            writer,
            topics,
            channels,
            counts: vec![0; n],
            span: None,
            last_flush: 0,
            sequence: 0,
        })
    }

    /// Writes a CDR payload (with its 4-byte header) on topic `topic` at
    /// `time_ns` (log and publish time: simulated time in the engine).
    pub fn write(&mut self, topic: usize, time_ns: u64, payload: &[u8]) -> Result<(), BagError> {
        let path = self.dir.join(&self.file_name);
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer.write_to_known_channel(&header, payload).map_err(mcap_err(&path))?;
        self.counts[topic] += 1;
        self.span = Some(self.span.map_or((time_ns, time_ns), |(a, b)| (a.min(time_ns), b.max(time_ns))));
        if time_ns >= self.last_flush + FLUSH_PERIOD_NS {
            self.writer.flush().map_err(mcap_err(&path))?;
            self.last_flush = time_ns;
        }
        Ok(())
    }

    /// Encodes `message` and writes it.
    pub fn write_message<M: RosMessage>(
        &mut self,
        topic: usize,
        time_ns: u64,
        message: &M,
    ) -> Result<(), BagError> {
        let payload = perpetua_msgs::to_cdr(message).map_err(|e| BagError::NotABag(e.to_string()))?;
        self.write(topic, time_ns, &payload)
    }

    /// Finishes the MCAP file and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        let path = self.dir.join(&self.file_name);
        self.writer.finish().map_err(mcap_err(&path))?;
        let meta = metadata_yaml(&self.file_name, &self.topics, &self.counts, self.span);
        let meta_path = self.dir.join("metadata.yaml");
        std::fs::write(&meta_path, meta).map_err(io(&meta_path))?;
        Ok(BagSummary { dir: self.dir.clone(), counts: self.counts.clone(), span: self.span })
    }
}

/// The rosbag2 (version 9) `metadata.yaml` of one MCAP file.
pub fn metadata_yaml(file: &str, topics: &[TopicSpec], counts: &[u64], span: Option<(u64, u64)>) -> String {
    let (start, end) = span.unwrap_or((0, 0));
    let total: u64 = counts.iter().sum();
    let mut s = String::from("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n");
    let _ = writeln!(s, "  duration:\n    nanoseconds: {}", end - start);
    let _ = writeln!(s, "  starting_time:\n    nanoseconds_since_epoch: {start}");
    let _ = writeln!(s, "  message_count: {total}");
    s.push_str("  topics_with_message_count:\n");
    for (t, count) in topics.iter().zip(counts) {
        let _ = writeln!(s, "    - topic_metadata:\n        name: {}\n        type: {}", t.name, t.type_name);
        s.push_str("        serialization_format: cdr\n        offered_qos_profiles:\n");
        s.push_str(&t.qos.yaml("          "));
        let _ = writeln!(s, "        type_description_hash: {}\n      message_count: {count}", t.type_hash());
    }
    s.push_str("  compression_format: \"\"\n  compression_mode: \"\"\n");
    let _ = writeln!(s, "  relative_file_paths:\n    - {file}");
    let _ = writeln!(
        s,
        "  files:\n    - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      \
         duration:\n        nanoseconds: {}\n      message_count: {total}",
        end - start
    );
    s.push_str("  custom_data: ~\n  ros_distro: jazzy\n");
    s
}

/// The MCAP file of a bag directory (or the file itself).
pub fn mcap_file(bag: &Path) -> Result<PathBuf, BagError> {
    if bag.is_file() {
        return Ok(bag.to_owned());
    }
    let entries = std::fs::read_dir(bag).map_err(io(bag))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files
        .into_iter()
        .next()
        .ok_or_else(|| BagError::NotABag(format!("{} holds no .mcap file", bag.display())))
}

/// One topic of a bag as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Name.
    pub name: String,
    /// ROS type.
    pub type_name: String,
    /// Messages.
    pub count: u64,
}

/// What is in a bag: its topics, span and messages, in the file's order.
#[derive(Debug, Clone, PartialEq)]
pub struct BagContents {
    /// Topics in channel order.
    pub topics: Vec<TopicInfo>,
    /// (topic index, log time ns, payload), as stored.
    pub messages: Vec<(usize, u64, Vec<u8>)>,
    /// Whether the file is a complete bag, undamaged (false: torn or
    /// damaged, read as far as it goes).
    pub complete: bool,
    /// Where the file ends before its end, if it does (a recorder killed).
    pub torn_at: Option<u64>,
    /// The damage found, each with its offset (chunks that fail their CRC
    /// or do not decompress, lengths past what holds them, messages of no
    /// channel), passed over.
    pub damage: Vec<bag_scan::Damage>,
    /// The clock that stamped the messages, if the bag says.
    pub clock: Option<BagClock>,
    /// Each topic's schema text and offered QoS as the file's records give them.
    schemas: Vec<(String, String)>,
}

/// Reads every intact message of a bag, read as untrusted input
/// ([`bag_scan`]): a torn file (a recorder killed before it finished) is
/// read up to its last complete chunk, a damaged one around its damage.
pub fn read(bag: &Path) -> Result<BagContents, BagError> {
    let path = mcap_file(bag)?;
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    let mut scan =
        bag_scan::scan(&bytes).map_err(|e| BagError::NotABag(format!("{}: {e}", path.display())))?;
    let mut topics: Vec<TopicInfo> = Vec::new();
    let mut schemas = Vec::new();
    let mut index: BTreeMap<u16, usize> = BTreeMap::new();
    let complete = scan.complete();
    let scanned = std::mem::take(&mut scan.messages);
    let mut messages = Vec::with_capacity(scanned.len());
    for m in scanned {
        let i = *index.entry(m.channel_id).or_insert_with(|| {
            let channel = &scan.channels[&m.channel_id];
            let schema = scan.schemas.get(&channel.schema_id);
            topics.push(TopicInfo {
                name: channel.topic.clone(),
                type_name: schema.map_or(String::new(), |s| s.0.clone()),
                count: 0,
            });
            schemas.push((
                schema.map_or(String::new(), |s| String::from_utf8_lossy(&s.1).into_owned()),
                channel.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
            ));
            topics.len() - 1
        });
        topics[i].count += 1;
        messages.push((i, m.log_time, m.data));
    }
    let clock = scan
        .metadata
        .iter()
        .find(|(name, _)| name == CLOCK_METADATA)
        .and_then(|(_, m)| m.get("clock"))
        .and_then(|c| BagClock::from_name(c));
    Ok(BagContents { topics, messages, complete, torn_at: scan.torn_at, damage: scan.damage, clock, schemas })
}

/// Rewrites every intact message of a torn or damaged bag, and nothing
/// else, into a complete bag at `out`.
pub fn recover(bag: &Path, out: &Path) -> Result<BagSummary, BagError> {
    let contents = read(bag)?;
    let topics: Vec<TopicSpec> = contents
        .topics
        .iter()
        .zip(&contents.schemas)
        .map(|(t, (schema, qos_text))| TopicSpec {
            name: t.name.clone(),
            type_name: t.type_name.clone(),
            schema: schema.clone(),
            qos: Qos {
                transient_local: qos_text.contains("transient_local"),
                depth: qos_text
                    .lines()
                    .find_map(|l| l.trim().strip_prefix("depth:").and_then(|d| d.trim().parse().ok()))
                    .unwrap_or(10),
            },
        })
        .collect();
    let mut writer = BagWriter::create(out, topics, contents.clock)?;
    for (topic, time, payload) in &contents.messages {
        writer.write(*topic, *time, payload)?;
    }
    writer.finish()
}
