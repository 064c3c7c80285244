//! The interface package under msgs/ as ROS 2's own rosidl tools read it:
//! every file translates to IDL and parses, and the members match the
//! generated Rust types field for field.

use std::path::PathBuf;
use std::process::Command;

use perpetua_msgs::{for_each_type, RosMessage};

#[test]
fn rosidl_accepts_the_interface_files_and_agrees_with_the_rust_types() {
    let mut lines = String::new();
    macro_rules! fields {
        ($t:ty) => {
            // serde_json keeps the struct's field order in a string.
            let json = serde_json::to_string(&<$t>::default()).unwrap();
            let names: Vec<String> = json_keys(&json);
            let record = serde_json::json!({ "type": <$t as RosMessage>::TYPE_NAME, "fields": names });
            lines.push_str(&record.to_string());
            lines.push('\n');
        };
    }
    for_each_type!(fields);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("fields.jsonl");
    std::fs::write(&file, lines).unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    // Debian's python3-rosidl lives in the system Python (tests/run.sh installs it).
    let out = Command::new("/usr/bin/python3")
        .arg(root.join("tests/python/check_rosidl.py"))
        .arg(root.join("msgs"))
        .arg(&file)
        .output()
        .expect("/usr/bin/python3 runs (tests/run.sh installs python3-rosidl)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    // 5 messages, 2 services (2 parts each), 1 action (3 parts).
    assert!(stdout.contains("12 passed, 0 failed"), "{stdout}");
}

/// The top-level keys of a JSON object, in order.
fn json_keys(json: &str) -> Vec<String> {
    let mut de = serde_json::Deserializer::from_str(json);
    struct Keys(Vec<String>);
    impl<'de> serde::de::Visitor<'de> for Keys {
        type Value = Vec<String>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(mut self, mut map: A) -> Result<Self::Value, A::Error> {
            while let Some((k, _)) = map.next_entry::<String, serde::de::IgnoredAny>()? {
                self.0.push(k);
            }
            Ok(self.0)
        }
    }
    serde::Deserializer::deserialize_map(&mut de, Keys(Vec::new())).unwrap()
}
