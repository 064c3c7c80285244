//! The CDR bytes and schema texts of every message type against
//! independent implementations (Python rosbags and mcap-ros2-support),
//! which build the types from the same files under msgs/.

mod common;
use common::python;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;

use perpetua_msgs::{for_each_type, to_cdr, RosMessage, Sample};

#[test]
fn cdr_bytes_and_schemas_match_rosbags_and_mcap_ros2() {
    let mut lines = String::new();
    let mut count = 0;
    macro_rules! samples {
        ($t:ty) => {
            for k in 0..6 {
                let v = <$t as Sample>::sample(k * 1009 + 17);
                let bytes = to_cdr(&v).unwrap();
                let record = serde_json::json!({
                    "type": <$t as RosMessage>::TYPE_NAME,
                    "schema": <$t as RosMessage>::SCHEMA,
                    "value": v,
                    "cdr": bytes.iter().fold(String::new(), |mut s, b| { let _ = write!(s, "{b:02x}"); s }),
                });
                lines.push_str(&record.to_string());
                lines.push('\n');
                count += 1;
            }
        };
    }
    for_each_type!(samples);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("samples.jsonl");
    std::fs::write(&file, lines).unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python())
        .arg(root.join("tests/python/check_msgs.py"))
        .arg(&file)
        .arg(root.join("msgs"))
        .output()
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    // Every sample and every standard definition was checked.
    let standard = std::fs::read_dir(root.join("msgs/rust/standard")).unwrap().count();
    assert!(standard >= 8);
    assert!(stdout.contains(" passed, 0 failed"), "{stdout}");
    let passed: usize =
        stdout.trim().rsplit('\n').next().unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(passed > count, "{passed} checks for {count} samples: {stdout}");
}
