//! The in-process experiment gives, bit for bit, the episodes.csv and
//! timeseries.csv that the engine gave before its nodes' logic became
//! protocol values (kept in tests/golden/ for seeds 1 and 7; the time
//! series as its SHA-256, 3 MB each).

use std::process::Command;

use sha2::{Digest, Sha256};

fn golden(name: &str) -> String {
    let path = format!("{}/tests/golden/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn seeds_1_and_7_give_the_golden_episodes_and_time_series() {
    for seed in ["1", "7"] {
        let dir = tempfile::tempdir().unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_perpetua"))
            .args(["--seed", seed, "--quiet", "--out"])
            .arg(dir.path())
            .output()
            .expect("perpetua runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let episodes = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
        let expected = golden(&format!("episodes_seed_{seed}.csv"));
        for (i, (a, b)) in episodes.lines().zip(expected.lines()).enumerate() {
            assert_eq!(a, b, "seed {seed}: episodes.csv line {}", i + 1);
        }
        assert_eq!(episodes.lines().count(), expected.lines().count(), "seed {seed}: episodes.csv rows");
        let series = std::fs::read(dir.path().join("timeseries.csv")).unwrap();
        let digest: String = Sha256::digest(&series).iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            digest,
            golden(&format!("timeseries_seed_{seed}.sha256")).trim(),
            "seed {seed}: timeseries.csv"
        );
    }
}
