//! Bags of the in-process engine read by independent readers (Python
//! mcap + mcap-ros2-support, rosbags), and a torn bag streamed and repaired.

mod common;
use common::python;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use perpetua_graph::bag;
use perpetua_msgs::RosMessage;

/// Every message of a bag decoded by the Rust types, as JSON lines.
fn expected(bag_dir: &Path, limit: Option<usize>) -> String {
    let contents = bag::read(bag_dir).unwrap();
    let mut out = String::new();
    for (topic, log_time, payload) in contents.messages.iter().take(limit.unwrap_or(usize::MAX)) {
        let t = &contents.topics[*topic];
        macro_rules! decode {
            ($($ty:ty),*) => {
                match t.type_name.as_str() {
                    $(n if n == <$ty>::TYPE_NAME => serde_json::to_value(perpetua_msgs::from_cdr::<$ty>(payload).unwrap()).unwrap(),)*
                    other => panic!("unexpected type {other}"),
                }
            };
        }
        use perpetua_msgs::{
            geometry_msgs::msg::*, perpetua_msgs::msg::*, rosgraph_msgs::msg::Clock,
            visualization_msgs::msg::MarkerArray,
        };
        let value = decode!(
            Clock,
            PoseStamped,
            PointStamped,
            UavState,
            RewardCollected,
            Bubbles,
            MarkerArray,
            LearningTelemetry
        );
        let _ =
            writeln!(out, "{}", serde_json::json!({"topic": t.name, "log_time": log_time, "value": value}));
    }
    out
}

fn check(bag_dir: &Path, expected: &str, mode: &str) -> String {
    let file = bag_dir.parent().unwrap().join(format!("{mode}.jsonl"));
    std::fs::write(&file, expected).unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python())
        .arg(root.join("tests/python/check_bag.py"))
        .arg(bag_dir)
        .arg(&file)
        .arg(mode)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    stdout
}

#[test]
#[cfg_attr(not(feature = "python-peers"), ignore = "needs the Python bag readers: bash tests/run.sh")]
fn independent_readers_decode_every_message_of_a_recorded_bag() {
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = common::q_htn_bag(dir.path(), "12");
    let meta = std::fs::read_to_string(bag_dir.join("metadata.yaml")).unwrap();
    for key in [
        "version: 9",
        "storage_identifier: mcap",
        "type_description_hash",
        "custom_data",
        "ros_distro",
        "offered_qos_profiles",
    ] {
        assert!(meta.contains(key), "metadata.yaml lacks {key}");
    }
    // Each topic's REP 2011 type hash, as rosbag2 writes it (tests/jazzy.rs
    // checks the generator's hashes against rosidl's).
    let types: Vec<&str> = meta.lines().filter_map(|l| l.trim().strip_prefix("type: ")).collect();
    let hashes: Vec<&str> =
        meta.lines().filter_map(|l| l.trim().strip_prefix("type_description_hash: ")).collect();
    assert_eq!(types.len(), hashes.len());
    assert!(types.len() >= 10, "{meta}");
    for (ty, hash) in types.iter().zip(&hashes) {
        assert_eq!(Some(*hash), perpetua_msgs::type_hash(ty), "{ty}");
    }
    let want = expected(&bag_dir, None);
    let n = want.lines().count();
    assert!(n > 1500, "{n} messages in 12 s");
    let stdout = check(&bag_dir, &want, "complete");
    assert!(stdout.contains(&format!("{} passed, 0 failed", n + 13)), "{stdout}");

    // bag info: ros2 bag info's facts and the episode.
    let out =
        Command::new(env!("CARGO_BIN_EXE_perpetua")).args(["bag", "info"]).arg(&bag_dir).output().unwrap();
    let info = String::from_utf8_lossy(&out.stdout);
    assert!(info.contains("Duration:          12.000000000s"), "{info}");
    assert!(info.contains("Start:             0.000000000 (simulated time)"), "the engine's clock: {info}");
    assert!(info.contains(&format!("Messages:          {n}")), "{info}");
    assert!(
        // Ticks 0 to 600, as the physics node publishes them.
        info.contains("Topic: /clock") && info.contains("Type: rosgraph_msgs/msg/Clock | Count: 601"),
        "{info}"
    );
    assert!(info.contains("UAV 0 (q_htn): pops"), "{info}");
}

#[test]
#[cfg_attr(not(feature = "python-peers"), ignore = "needs the Python bag readers: bash tests/run.sh")]
fn a_torn_bag_is_streamed_and_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = common::q_htn_bag(dir.path(), "60");
    let full = bag::read(&bag_dir).unwrap();
    assert!(full.complete);
    // What a killed recorder leaves: the file cut in the middle of a chunk.
    let file = bag::mcap_file(&bag_dir).unwrap();
    let bytes = std::fs::read(&file).unwrap();
    let torn_dir = dir.path().join("torn");
    std::fs::create_dir_all(&torn_dir).unwrap();
    std::fs::write(torn_dir.join("torn_0.mcap"), &bytes[..bytes.len() * 6 / 10]).unwrap();
    let torn = bag::read(&torn_dir).unwrap();
    assert!(!torn.complete);
    // Everything before the torn chunk survives; the chunks are flushed
    // every simulated second, so the torn one holds about a second at most.
    let last = torn.messages.iter().map(|m| m.1).max().unwrap();
    let before = full.messages.iter().filter(|m| m.1 < last).count();
    assert!(torn.messages.len() >= before, "lost messages from before {last} ns");
    let torn_chunk: Vec<u64> =
        full.messages.iter().map(|m| m.1).filter(|&t| t >= last).take(torn.messages.len()).collect();
    let cut_at = bytes.len() * 6 / 10;
    assert!(cut_at > 0 && !torn_chunk.is_empty());
    assert!(torn.messages.len() > full.messages.len() / 3);

    let stdout = check(&torn_dir, &expected(&torn_dir, None), "torn");
    assert!(stdout.contains(&format!("streamed {}", torn.messages.len())), "{stdout}");

    let repaired = dir.path().join("repaired");
    let out = Command::new(env!("CARGO_BIN_EXE_perpetua"))
        .args(["bag", "recover"])
        .arg(&torn_dir)
        .arg(&repaired)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fixed = bag::read(&repaired).unwrap();
    assert!(fixed.complete);
    let simulated = Some(bag::BagClock::Simulated);
    assert_eq!(
        (full.clock, torn.clock, fixed.clock),
        (simulated, simulated, simulated),
        "the clock survives a tear"
    );
    assert_eq!(fixed.messages.len(), torn.messages.len());
    let want = expected(&repaired, None);
    let stdout = check(&repaired, &want, "complete");
    assert!(stdout.contains(" passed, 0 failed"), "{stdout}");
}

#[test]
fn the_sample_bag_in_bags_is_complete() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("bags/sample_q_htn");
    let c = bag::read(&dir).unwrap();
    assert!(c.complete);
    assert_eq!(c.clock, Some(bag::BagClock::Simulated));
    assert_eq!(c.topics.len(), 13);
    let meta = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    assert!(meta.contains("version: 9"));
    assert!(!meta.contains("type_description_hash: \"\""), "every topic has its type hash: {meta}");
}
