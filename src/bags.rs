//! `perpetua bag info` and `perpetua bag recover`, and the experiment's
//! `--bags DIR`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{anyhow, Context as _};
use clap::Subcommand;
use perpetua_engine::experiment::run_episodes_observed;
use perpetua_engine::{Config, EpisodeResult, EpisodeSpec};
use perpetua_graph::bag::{self, BagContents};
use perpetua_graph::recorder::BagRecorder;
use perpetua_msgs::perpetua_msgs::msg::{LearningTelemetry, RewardCollected};

#[derive(Subcommand, Debug)]
pub(crate) enum BagCommand {
    /// What `ros2 bag info` prints (duration, start, topics, types, counts), and the episode's summary.
    Info {
        /// A bag directory (or its .mcap file).
        bag: PathBuf,
    },
    /// Rewrite a torn bag (its recorder killed) into a complete one.
    Recover {
        /// The torn bag directory or .mcap file.
        bag: PathBuf,
        /// The new bag directory.
        out: PathBuf,
    },
}

#[derive(clap::Args, Debug)]
pub(crate) struct RecordArgs {
    /// The new bag directory (default: bags/record_<unix seconds>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Only these topics (default: every topic of the graph).
    #[arg(long, value_delimiter = ',', value_name = "TOPICS")]
    topics: Option<Vec<String>>,
    /// UAVs in the graph.
    #[arg(long, default_value_t = 2)]
    uavs: usize,
}

#[derive(clap::Args, Debug)]
pub(crate) struct ReplayArgs {
    /// The bag directory (or .mcap file).
    bag: PathBuf,
    /// Playback rate: 2.0 plays twice as fast.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Only these topics.
    #[arg(long, value_delimiter = ',', value_name = "TOPICS")]
    topics: Option<Vec<String>>,
    /// Also publish /clock from the bag's times (when the bag has no /clock of its own).
    #[arg(long)]
    clock: bool,
}

/// The default place of a new recording.
pub(crate) fn default_bag_dir(prefix: &str) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    PathBuf::from("bags").join(format!("{prefix}_{secs}"))
}

pub(crate) fn record(args: &RecordArgs) -> anyhow::Result<()> {
    perpetua_ros::runtime::exit_on_panic();
    let dir = args.out.clone().unwrap_or_else(|| default_bag_dir("record"));
    let stop = perpetua_ros::bag_nodes::stop_on_signals()?;
    eprintln!("perpetua record: recording into {}; SIGINT or SIGTERM finishes the bag", dir.display());
    let summary = perpetua_ros::bag_nodes::record(&dir, args.uavs, args.topics.as_deref(), stop)?;
    let total: u64 = summary.counts.iter().sum();
    eprintln!("perpetua record: {total} messages in {}", dir.display());
    Ok(())
}

pub(crate) fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    perpetua_ros::runtime::exit_on_panic();
    // Ctrl-C ends the replay's waits, and the replay, cleanly.
    perpetua_ros::bag_nodes::stop_on_signals()?;
    let sent = perpetua_ros::bag_nodes::replay(&args.bag, args.rate, args.topics.as_deref(), args.clock)?;
    eprintln!("perpetua replay: published {sent} messages");
    Ok(())
}

pub(crate) fn run(command: &BagCommand) -> anyhow::Result<()> {
    match command {
        BagCommand::Info { bag } => {
            let contents = bag::read(bag).with_context(|| format!("reading {}", bag.display()))?;
            print!("{}", info(bag, &contents));
            // A damaged bag is shown, as far as it reads, and is an error.
            match contents.damage.first() {
                None => Ok(()),
                Some(d) => Err(anyhow::anyhow!(
                    "{}: {} damaged part(s), the first at {d}",
                    bag::mcap_file(bag).unwrap_or_else(|_| bag.clone()).display(),
                    contents.damage.len()
                )),
            }
        }
        BagCommand::Recover { bag, out } => {
            let contents = bag::read(bag).with_context(|| format!("reading {}", bag.display()))?;
            for d in &contents.damage {
                eprintln!("perpetua bag recover: {}: {d}; passed over", bag.display());
            }
            let summary = bag::recover(bag, out).with_context(|| format!("recovering {}", bag.display()))?;
            let total: u64 = summary.counts.iter().sum();
            println!("recovered {total} messages into {}", out.display());
            Ok(())
        }
    }
}

fn stamp(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// The `ros2 bag info` text and the episode summary.
pub(crate) fn info(path: &Path, c: &BagContents) -> String {
    use std::fmt::Write as _;
    let file = bag::mcap_file(path).map(|p| p.display().to_string()).unwrap_or_default();
    let size = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
    let (start, end) = c.messages.iter().fold((u64::MAX, 0), |(a, b), m| (a.min(m.1), b.max(m.1)));
    let (start, end) = if c.messages.is_empty() { (0, 0) } else { (start, end) };
    let mut s = String::new();
    let _ = writeln!(s, "Files:             {file}");
    let _ = writeln!(s, "Bag size:          {:.1} KiB", size as f64 / 1024.0);
    let _ = writeln!(s, "Storage id:        mcap");
    let _ = writeln!(s, "Duration:          {}s", stamp(end - start));
    let clock = c.clock.map_or("clock not recorded in the bag", |c| c.describe());
    let _ = writeln!(s, "Start:             {} ({clock})", stamp(start));
    let _ = writeln!(s, "End:               {} ({clock})", stamp(end));
    let _ = writeln!(s, "Messages:          {}", c.messages.len());
    let width = c.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    for (i, t) in c.topics.iter().enumerate() {
        let lead = if i == 0 { "Topic information: " } else { "                   " };
        let _ = writeln!(
            s,
            "{lead}Topic: {:width$} | Type: {} | Count: {} | Serialization Format: cdr",
            t.name, t.type_name, t.count
        );
    }
    for d in &c.damage {
        let _ = writeln!(s, "Damaged:           {d}; passed over");
    }
    if let Some(at) = c.torn_at {
        let _ = writeln!(
            s,
            "Torn:              the file ends at offset {at}, before its summary; `perpetua bag recover` rewrites it"
        );
    } else if !c.complete && c.damage.is_empty() {
        let _ = writeln!(s, "Incomplete:        the file has no footer; `perpetua bag recover` rewrites it");
    }
    // The episode: per UAV, from its telemetry and reward topics.
    let mut uavs = Vec::new();
    for (i, t) in c.topics.iter().enumerate() {
        if let Some(rest) = t.name.strip_prefix("/uav_").and_then(|r| r.strip_suffix("/telemetry")) {
            let uav: usize = rest.parse().unwrap_or(0);
            let last = c
                .messages
                .iter()
                .filter(|m| m.0 == i)
                .filter_map(|m| perpetua_msgs::from_cdr::<LearningTelemetry>(&m.2).ok())
                .max_by_key(|m| m.decisions);
            let reward_topic = format!("/uav{uav}_reward_collected");
            let pops = c.topics.iter().position(|t| t.name == reward_topic).map_or(0, |j| {
                c.messages
                    .iter()
                    .filter(|m| m.0 == j && perpetua_msgs::from_cdr::<RewardCollected>(&m.2).is_ok())
                    .count()
            });
            uavs.push((uav, last, pops));
        }
    }
    uavs.sort_by_key(|u| u.0);
    if !uavs.is_empty() {
        let _ = writeln!(s, "\nEpisode:");
        for (uav, last, pops) in uavs {
            match last {
                Some(m) => {
                    let _ = writeln!(
                        s,
                        "  UAV {uav} ({}): pops {pops}, cumulative reward {:.3}, states visited {}, decisions {}",
                        m.algorithm, m.cumulative_reward, m.states_visited, m.decisions
                    );
                }
                None => {
                    let _ = writeln!(s, "  UAV {uav}: pops {pops}, no decisions recorded");
                }
            }
        }
    }
    s
}

/// The experiment's episodes with one bag each under `dir`:
/// `<dir>/<algorithm>_<episode>`.
pub(crate) fn run_with_bags(
    config: &Config,
    specs: &[EpisodeSpec],
    threads: usize,
    dir: &Path,
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> anyhow::Result<Vec<EpisodeResult>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    // Episode numbers within each algorithm, as in episodes.csv.
    let mut names = Vec::new();
    let mut seen = std::collections::HashMap::new();
    for s in specs {
        let k = seen.entry(s.algorithm).or_insert(0usize);
        names.push(dir.join(format!("{}_{:02}", s.algorithm, k)));
        *k += 1;
    }
    for n in &names {
        if n.exists() {
            return Err(anyhow!("{} exists already; give --bags a new or empty directory", n.display()));
        }
    }
    let errors = Mutex::new(Vec::new());
    let make = |i: usize, spec: &EpisodeSpec| match BagRecorder::create(
        &names[i],
        spec.starts.len(),
        spec.algorithm,
    ) {
        Ok(r) => Some(r),
        Err(e) => {
            errors.lock().expect("not poisoned").push(e.to_string());
            None
        }
    };
    let finish = |r: Option<BagRecorder>| {
        if let Some(Err(e)) = r.map(BagRecorder::finish) {
            errors.lock().expect("not poisoned").push(e.to_string());
        }
    };
    let results = run_episodes_observed(config, specs, threads, &make, &finish, on_done);
    let errors = errors.into_inner().expect("not poisoned");
    if let Some(e) = errors.first() {
        return Err(anyhow!("writing the bags: {e}"));
    }
    Ok(results)
}
