//! The `perpetua` command as a user runs it: the experiment's files, its
//! flags, and clear errors with a non-zero exit for bad input.

use std::path::Path;
use std::process::{Command, Output};

fn perpetua(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_perpetua")).args(args).output().expect("perpetua runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn the_experiment_writes_every_output_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let o = perpetua(&["--duration", "30", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("| q_htn | 30 |"), "{stdout}");
    assert!(stdout.contains("reward ~19 [19, 21]"), "the thesis's figures beside ours: {stdout}");
    assert!(stdout.contains("planning collects more:"), "{stdout}");
    assert!(stdout.contains("pops/s, last 60 s (share of the limit)"), "{stdout}");
    assert!(stdout.contains("The limit: 0."), "{stdout}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["seed", "duration_s", "world", "wall_s", "algorithms", "comparisons"] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["duration_s"], 30.0);
    assert!(summary["limit"]["pops_per_s"].as_f64().is_some_and(|l| l > 0.0), "{}", summary["limit"]);
    assert!(summary["algorithms"]["q_htn"]["final_pop_rate"]["mean"].is_number());
    for a in ["q", "q_htn", "random", "htn_only"] {
        let s = &summary["algorithms"][a];
        assert_eq!(s["episodes"], 30, "{a}");
        for m in [
            "cumulative_reward_sum",
            "pops_sum",
            "states_visited_uav_0",
            "states_visited_uav_1",
            "collisions",
        ] {
            for k in ["mean", "sd", "min", "max"] {
                assert!(s[m][k].is_number(), "{a}.{m}.{k}");
            }
        }
    }
    let c = &summary["comparisons"][0];
    assert_eq!((c["a"].as_str(), c["b"].as_str()), (Some("q_htn"), Some("q")));
    for k in ["welch_p", "mann_whitney_p", "brown_forsythe_p"] {
        assert!(c[k].is_number(), "{k}");
    }

    let episodes = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert_eq!(episodes.lines().count(), 1 + 120);
    let timeseries = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    // 31 samples (0..=30 s) x 2 UAVs x 120 episodes, and the header.
    assert_eq!(timeseries.lines().count(), 1 + 31 * 2 * 120);
    assert!(std::fs::read_to_string(out.join("summary.md")).unwrap().contains("Brown-Forsythe"));

    let figures: Vec<_> =
        std::fs::read_dir(out.join("figures")).unwrap().map(|e| e.unwrap().path()).collect();
    for n in 1..=12 {
        let prefix = format!("fig_4_{n:02}_");
        let fig = figures
            .iter()
            .find(|p| p.file_name().unwrap().to_str().unwrap().starts_with(&prefix))
            .unwrap_or_else(|| panic!("figure 4.{n} is missing"));
        let bytes = std::fs::read(fig).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", fig.display());
        assert!(bytes.len() > 10_000, "{} looks empty", fig.display());
    }
}

#[test]
fn results_do_not_change_with_jobs_or_algorithms() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["--duration", "20", "--quiet", "--seed", "5", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = perpetua(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(out.join("episodes.csv")).unwrap()
    };
    let one = run("one", &["--jobs", "1"]);
    let two = run("two", &["--jobs", "2"]);
    assert_eq!(one, two);
    let q_htn_only = run("q_htn", &["--algorithms", "q_htn"]);
    let rows = |csv: &str, a: &str| -> Vec<String> {
        csv.lines().filter(|l| l.starts_with(&format!("{a},"))).map(str::to_owned).collect()
    };
    assert_eq!(rows(&one, "q_htn"), rows(&q_htn_only, "q_htn"));
    assert_eq!(rows(&q_htn_only, "q").len(), 0);
}

#[test]
fn bad_configuration_is_a_clear_error_and_a_non_zero_exit() {
    let cases: [(&[&str], &str); 6] = [
        (
            &["--set", "world.acceptance_radius=-1"],
            "world.acceptance_radius: must be a positive finite number",
        ),
        (&["--set", "world.acceptance_radiuss=1"], "unknown key 'acceptance_radiuss'"),
        (&["--algorithms", "q,sarsa"], "unknown algorithm 'sarsa'; allowed: q, q_htn, random, htn_only"),
        (&["--duration", "0"], "duration_s: must be a positive finite number"),
        (&["--set", "physics.dt=nan"], "physics.dt"),
        (&["--world", "/nonexistent/world.toml"], "cannot read world file"),
    ];
    for (args, expected) in cases {
        let mut a = args.to_vec();
        a.extend_from_slice(&["--out", "/nonexistent/never-written"]);
        let o = perpetua(&a);
        assert!(!o.status.success(), "{args:?} should fail");
        assert!(stderr(&o).contains(expected), "{args:?}: {}", stderr(&o));
    }
    assert!(!Path::new("/nonexistent/never-written").exists());
}

#[test]
fn help_documents_every_flag() {
    let o = perpetua(&["experiment", "--help"]);
    let help = String::from_utf8_lossy(&o.stdout);
    for flag in ["--seed", "--duration", "--algorithms", "--world", "--out", "--jobs", "--set"] {
        assert!(help.contains(flag), "{flag} missing from --help:\n{help}");
    }
    let o = perpetua(&["--help"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("bench"));
}

#[test]
fn the_limit_gives_its_figure_and_what_it_assumes() {
    let o = perpetua(&["limit"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for says in [
        "pops/s: the most the 2 UAV(s) of this world can collect together",
        "the laws alone",
        "The hop model",
        "not modelled",
    ] {
        assert!(stdout.contains(says), "{says}: {stdout}");
    }
    let o = perpetua(&["limit", "--json", "--set", "physics.v_max=0.8"]);
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (faster, per_uav) = (json["pops_per_s"].as_f64().unwrap(), json["uav_pops_per_s"].as_f64().unwrap());
    let o = perpetua(&["limit", "--json"]);
    let default: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(faster > default["pops_per_s"].as_f64().unwrap(), "faster UAVs can collect more");
    assert!(faster <= 2.0 * per_uav + 1e-12 && faster <= json["laws_pops_per_s"].as_f64().unwrap());

    let large = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_scripts/worlds/large.toml");
    let o = perpetua(&["limit", "--world", large]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no bound for this world") && stderr(&o).contains("states per UAV"),
        "{}",
        stderr(&o)
    );
    let o = perpetua(&["limit", "--set", "world.acceptance_radius=-1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("world.acceptance_radius"), "{}", stderr(&o));
}

#[test]
fn a_world_file_runs_the_large_world() {
    let dir = tempfile::tempdir().unwrap();
    let world = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_scripts/worlds/large.toml");
    let out = dir.path().join("large");
    let o = perpetua(&["--world", world, "--duration", "20", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["algorithms"]["q"]["states_visited_uav_7"].is_object());
}

#[test]
fn a_node_refuses_unknown_and_ill_typed_parameters_by_name() {
    let cases: [(&[&str], &str); 11] = [
        (
            &["node", "physics", "--ros-args", "-p", "real_time_factor:=fast"],
            "parameter 'real_time_factor' is of type double, not string",
        ),
        (
            &["node", "physics", "--ros-args", "-p", "warp_speed:=9"],
            "unknown parameter 'warp_speed' for node /physics; declared:",
        ),
        (
            &["node", "uav_controller", "--ros-args", "-p", "uav_id:=0.5"],
            "parameter 'uav_id' is of type integer, not double",
        ),
        (&["node", "action_server", "--ros-args", "--bogus"], "unknown ROS argument '--bogus'"),
        // Start refuses what a run-time set refuses.
        (
            &["node", "physics", "--ros-args", "-p", "real_time_factor:=-1.0"],
            "parameter 'real_time_factor' is -1; allowed: a finite number, at least 0",
        ),
        (
            &["node", "physics", "--ros-args", "-p", "duration_s:=-5.0"],
            "parameter 'duration_s' is -5; allowed: a finite number, at least 0",
        ),
        (
            &["node", "physics", "--ros-args", "-p", "starts:=[-2.0, 1.0, 9.0, -1.0, 1.0, 3.0]"],
            "parameter 'starts': UAV 0 starts at [-2.0, 1.0, 9.0], which is not a way-point of the grid",
        ),
        (
            &["node", "uav_controller", "--ros-args", "-p", "algorithm:=bogus"],
            "parameter 'algorithm' is 'bogus'; allowed: one of q, q_htn, random, htn_only",
        ),
        (
            &["node", "uav_controller", "--ros-args", "-p", "uav_id:=7"],
            "parameter 'uav_id' is 7; it must be from 0 to 1",
        ),
        (&["node", "action_server", "--ros-args", "-p", "uavs:=0"], "allowed: an integer from 1 to 64"),
        (
            &["node", "teleporter"],
            "unknown node 'teleporter'; the nodes are physics, action_server, uav_controller",
        ),
    ];
    for (args, expected) in cases {
        let o = perpetua(args);
        assert!(!o.status.success(), "{args:?} should fail");
        assert!(stderr(&o).contains(expected), "{args:?}: {}", stderr(&o));
    }
    // The thin node programs say the same.
    let o =
        Command::new(env!("CARGO_BIN_EXE_physics")).args(["--ros-args", "-p", "seed:=x"]).output().unwrap();
    assert!(
        !o.status.success() && stderr(&o).contains("parameter 'seed' is of type integer, not string"),
        "{}",
        stderr(&o)
    );
}
