//! `perpetua sweep` as a user runs it: the grid's files, resuming without
//! running a unit twice, shards that merge into the unsharded run, and
//! clear errors for bad sweeps.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

fn perpetua(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_perpetua")).args(args).output().expect("perpetua runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A small two-key sweep: 4 points, short episodes, q and q_htn.
const GRID: [&str; 10] = [
    "sweep",
    "--set",
    "world.acceptance_radius=0.9,1.0",
    "--set",
    "physics.v_max=0.4,0.5",
    "--algorithms",
    "q,q_htn",
    "--duration",
    "12",
    "--quiet",
];

fn sweep(out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&str> = GRID.to_vec();
    args.extend(["--out", out.to_str().unwrap()]);
    args.extend(extra);
    perpetua(&args)
}

fn read(path: &Path) -> String {
    fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_sweep_writes_its_grid_and_a_rerun_runs_only_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = sweep(&out, &["--seeds", "2"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    assert!(
        stdout.contains("4 points x 2 seed(s) = 8 units; 0 already done, 8 to run (480 episodes)"),
        "{stdout}"
    );
    assert!(stdout.contains("| world.acceptance_radius | physics.v_max | collects more |"), "{stdout}");

    let rows = read(&out.join("sweep.csv"));
    let header = rows.lines().next().unwrap();
    assert!(header.starts_with("world.acceptance_radius,physics.v_max,seed,algorithm,episode,"), "{header}");
    // 4 points x 2 seeds x 60 episodes.
    assert_eq!(rows.lines().count(), 1 + 4 * 2 * 60);
    assert!(rows.lines().any(|l| l.starts_with("1.0,0.4,2,q_htn,29,")), "the last episode of a unit");
    let points = read(&out.join("points.csv"));
    assert_eq!(points.lines().count(), 1 + 4 * 2, "a row per point and algorithm");
    assert!(points.lines().nth(1).unwrap().starts_with("0.9,0.4,2,q,60,"), "{points}");
    let json: serde_json::Value = serde_json::from_str(&read(&out.join("points.json"))).unwrap();
    assert_eq!(json.as_array().unwrap().len(), 4);
    assert_eq!(json[0]["claims"].as_array().unwrap().len(), 3);
    for figure in ["claims.png", "effects.png", "means.png"] {
        assert!(fs::metadata(out.join("figures").join(figure)).unwrap().len() > 10_000, "{figure}");
    }

    // Again: nothing runs. A unit removed and one cut short run again, and
    // the results are what they were.
    let o = sweep(&out, &["--seeds", "2"]);
    assert!(text(&o.stdout).contains("8 already done, 0 to run"), "{}", text(&o.stdout));
    let units = out.join("units");
    fs::remove_file(units.join("point0001_seed2.csv")).unwrap();
    let cut = units.join("point0003_seed1.csv");
    let half: String = read(&cut).lines().take(20).map(|l| format!("{l}\n")).collect();
    fs::write(&cut, half).unwrap();
    let o = sweep(&out, &["--seeds", "2"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("6 already done, 2 to run (120 episodes)"), "{}", text(&o.stdout));
    assert!(
        text(&o.stderr).contains("point0003_seed1.csv: 19 episodes where the unit has 60"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(read(&out.join("sweep.csv")), rows);
    assert_eq!(read(&out.join("points.csv")), points);

    // Another sweep in the same directory is refused.
    let o = sweep(&out, &["--seeds", "3"]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("holds another sweep"), "{}", text(&o.stderr));
}

#[test]
fn three_shards_merged_equal_one_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    assert!(sweep(&whole, &[]).status.success());
    let shards: Vec<_> = (1..=3).map(|i| dir.path().join(format!("shard{i}"))).collect();
    for (i, shard) in shards.iter().enumerate() {
        let o = sweep(shard, &["--shard", &format!("{}/3", i + 1)]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(text(&o.stdout).contains("the results are written once all are"), "{}", text(&o.stdout));
        assert!(!shard.join("sweep.csv").exists());
    }
    let dirs: Vec<&str> = shards.iter().map(|p| p.to_str().unwrap()).collect();

    // Two of three shards: the merge says what is missing.
    let merged = dir.path().join("merged");
    let o = perpetua(&["sweep", "merge", dirs[0], dirs[1], "--out", merged.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("1 of 4 units are missing (e.g. point0002_seed1.csv)"),
        "{}",
        text(&o.stderr)
    );

    let o = perpetua(&["sweep", "merge", dirs[0], dirs[1], dirs[2], "--out", merged.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    for file in ["sweep.csv", "points.csv", "points.json"] {
        assert_eq!(read(&merged.join(file)), read(&whole.join(file)), "{file}");
    }
    // A shard of another sweep does not merge.
    let other = dir.path().join("other");
    let o = perpetua(&[
        "sweep",
        "--set",
        "world.acceptance_radius=0.9,0.95",
        "--duration",
        "4",
        "--algorithms",
        "q",
        "--quiet",
        "--out",
        other.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = perpetua(&["sweep", "merge", dirs[0], other.to_str().unwrap()]);
    assert!(text(&o.stderr).contains("hold different sweeps"), "{}", text(&o.stderr));
}

#[test]
fn one_swept_key_draws_its_figures_over_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = perpetua(&[
        "sweep",
        "--set",
        "world.acceptance_radius=0.90:0.98:0.04",
        "--set",
        "agent.alpha=0.2",
        "--algorithms",
        "q,q_htn",
        "--duration",
        "12",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    assert!(stdout.contains("3 points x 1 seed(s)"), "{stdout}");
    for value in ["| 0.90 |", "| 0.94 |", "| 0.98 |"] {
        assert!(stdout.contains(value), "{value}: {stdout}");
    }
    let plan: serde_json::Value = serde_json::from_str(&read(&out.join("sweep.json"))).unwrap();
    assert_eq!(plan["fixed"][0], "agent.alpha=0.2", "a key with one value is set at every point");
    for figure in ["claims.png", "effects.png", "means.png"] {
        assert!(out.join("figures").join(figure).exists(), "{figure}");
    }
}

#[test]
fn bad_sweeps_are_clear_errors_with_a_non_zero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let out = out.to_str().unwrap();
    for (args, says) in [
        (vec!["sweep", "--set", "world.acceptance_radius=0.9"], "nothing to sweep"),
        (
            vec!["sweep", "--set", "world.acceptance_radius=0.9,-1"],
            "at sweep point world.acceptance_radius=-1",
        ),
        (vec!["sweep", "--set", "world.no_such_key=1,2"], "unknown key 'no_such_key'"),
        (vec!["sweep", "--set", "world.acceptance_radius=1.0:0.9:0.1"], "stop is below start"),
        (vec!["sweep", "--set", "world.acceptance_radius=0.9,1.0", "--shard", "4/3"], "must be i/n"),
        (vec!["sweep", "--set", "world.acceptance_radius=0.9,1.0", "--seeds", "0"], "at least 1"),
        (
            vec!["sweep", "--set", "world.acceptance_radius=0.9,1.0", "--algorithms", "q,best"],
            "unknown algorithm 'best'",
        ),
        (vec!["sweep", "merge", out], "a sweep's output?"),
    ] {
        let mut args = args.clone();
        if args[1] != "merge" {
            args.extend(["--out", out]);
        }
        let o = perpetua(&args);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(text(&o.stderr).contains(says), "{args:?}: {}", text(&o.stderr));
        assert!(!Path::new(out).join("units").exists() || args.contains(&"merge"), "{args:?} wrote units");
    }
}
