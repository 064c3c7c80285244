//! The four nodes as real processes over real DDS (RTPS on loopback):
//! an episode where both UAVs move and learn, pops and relapses seen from
//! outside, the bubble services, a move goal from a test client, the
//! parameters and an external /clock.

mod common;

use std::time::{Duration, Instant};

use common::*;
use perpetua_msgs::perpetua_msgs::msg::{Bubbles, LearningTelemetry, RewardCollected};

fn seconds(t: &perpetua_msgs::builtin_interfaces::msg::Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

#[test]
fn an_episode_over_dds_moves_learns_pops_and_relapses() {
    let domain = domain(0);
    let mut node = test_node(domain, "observer");
    let mut telemetry = Vec::new();
    let mut rewards = Vec::new();
    for uav in 0..2 {
        telemetry.push(subscribe_all::<LearningTelemetry>(&mut node, &format!("/uav_{uav}/telemetry")));
        rewards.push(subscribe_all::<RewardCollected>(&mut node, &format!("/uav{uav}_reward_collected")));
    }
    let bubbles_sub = subscribe_all::<Bubbles>(&mut node, "/bubbles");

    let bags = tempfile::tempdir().unwrap();
    let bag_dir = bags.path().join("episode");
    let mut launch = start(
        domain,
        &[
            "launch",
            "--duration",
            "40",
            "--rtf",
            "5",
            "--algorithm",
            "q_htn",
            "--record",
            bag_dir.to_str().unwrap(),
        ],
    );
    let (mut tel, mut rew, mut bub) = (vec![vec![], vec![]], vec![vec![], vec![]], vec![]);
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        for u in 0..2 {
            drain(&telemetry[u], &mut tel[u]);
            drain(&rewards[u], &mut rew[u]);
        }
        drain(&bubbles_sub, &mut bub);
        if let Some(status) = launch.0.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the launch did not end");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success(), "perpetua launch failed: {status}");
    // The bag is complete once the launch has ended: the observer waits
    // until it has as many reward messages (the last may still be on their
    // way), then takes what else came.
    let recorded = perpetua_graph::bag::read(&bag_dir).unwrap();
    let in_bag: Vec<Vec<RewardCollected>> = (0..2)
        .map(|u| {
            let topic = recorded.topics.iter().position(|t| t.name == format!("/uav{u}_reward_collected"));
            recorded
                .messages
                .iter()
                .filter(|m| Some(m.0) == topic)
                .map(|m| perpetua_msgs::from_cdr(&m.2).unwrap())
                .collect()
        })
        .collect();
    until("the bag's reward messages at the observer", 10, || {
        for u in 0..2 {
            drain(&rewards[u], &mut rew[u]);
        }
        (0..2).all(|u| rew[u].len() >= in_bag[u].len()).then_some(())
    });
    for u in 0..2 {
        drain(&telemetry[u], &mut tel[u]);
    }
    drain(&bubbles_sub, &mut bub);

    for u in 0..2 {
        let t = &tel[u];
        assert!(t.len() >= 8, "UAV {u} made {} decisions in 40 s", t.len());
        let decisions: Vec<u64> = t.iter().map(|m| m.decisions).collect();
        assert!(
            decisions.windows(2).all(|w| w[1] == w[0] + 1),
            "one telemetry message per decision: {decisions:?}"
        );
        assert!(t.iter().all(|m| m.algorithm == "q_htn" && m.uav_id == u as u32));
        assert!(t.last().unwrap().states_visited >= 2);
        // Every pop is one reward message with the UAV's running total.
        let totals: Vec<u32> = rew[u].iter().map(|r| r.total).collect();
        assert_eq!(totals, (1..=rew[u].len() as u32).collect::<Vec<_>>(), "UAV {u}");
        // What the controller learned is what the action server credited
        // for its finished moves.
        assert!(t.last().unwrap().pops as usize <= rew[u].len());
    }
    let pops: usize = rew.iter().map(Vec::len).sum();
    assert!(pops >= 3, "only {pops} pops in 40 s of q_htn");
    // Each popped bubble is unavailable until at least 3 s after its pop.
    for r in rew.iter().flatten() {
        let t_pop = seconds(&r.header.stamp);
        let back = bub
            .iter()
            .filter(|b| seconds(&b.header.stamp) > t_pop)
            .find(|b| b.bubbles.iter().any(|x| x.name == r.bubble_name && x.available));
        if let Some(b) = back {
            assert!(seconds(&b.header.stamp) + 1e-6 >= t_pop + 3.0, "{} back too soon", r.bubble_name);
        }
    }
    // The recorder started by the launch has every reward message too.
    assert!(recorded.complete, "the launch finished its bag");
    for (u, observed) in rew.iter().enumerate() {
        assert_eq!(&in_bag[u], observed, "UAV {u}'s rewards in the bag");
    }
    let relapsed = rew.iter().flatten().filter(|r| {
        let t_pop = seconds(&r.header.stamp);
        bub.iter().any(|b| {
            seconds(&b.header.stamp) > t_pop
                && b.bubbles.iter().any(|x| x.name == r.bubble_name && x.available)
        })
    });
    assert!(relapsed.count() >= 1, "no bubble came back");
}

#[test]
fn the_dds_engine_writes_the_experiments_outputs_and_agrees_with_the_in_process_engine() {
    // Each run's two episodes use this domain and the next.
    let domain = domain(6);
    let dir = tempfile::tempdir().unwrap();
    let points = "experiment.start_points=[[-2.0, 0.0, 2.0], [-2.0, 1.0, 2.0]]";
    let run = |engine: &str, algorithm: &str| {
        let out = dir.path().join(format!("{engine}_{algorithm}"));
        let args = [
            "experiment",
            "--engine",
            engine,
            "--duration",
            "60",
            "--algorithms",
            algorithm,
            "--set",
            points,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        let status = start(domain, &args).0.wait().unwrap();
        assert!(status.success(), "--engine {engine} failed");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert!(out.join("figures").is_dir() && out.join("timeseries.csv").is_file());
        let series = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
        (
            summary["algorithms"][algorithm].clone(),
            common::episodes_without_unobserved(&out.join("episodes.csv")),
            series,
        )
    };
    for algorithm in ["q_htn", "q"] {
        let (dds, dds_episodes, dds_series) = run("dds", algorithm);
        let (_, inproc_episodes, inproc_series) = run("inproc", algorithm);
        assert_eq!(dds["episodes"], 2);
        assert!(dds["pops_sum"]["mean"].as_f64().unwrap() > 5.0, "{dds}");
        // The same seeds and, in lockstep, the same order of decisions: the
        // episodes are the same, decision for decision.
        assert_eq!(dds_episodes, inproc_episodes, "{algorithm}");
        // The metrics are rebuilt with the engine's own code: every second
        // of every UAV is the same, eps included.
        for (i, (a, b)) in dds_series.lines().zip(inproc_series.lines()).enumerate() {
            assert_eq!(a, b, "{algorithm}: timeseries.csv line {}", i + 1);
        }
        assert_eq!(dds_series.lines().count(), inproc_series.lines().count());
    }
}

#[test]
fn the_launcher_says_which_node_died() {
    let domain = domain(2);
    let mut command = std::process::Command::new(perpetua());
    perpetua::die_with_parent(&mut command);
    let child = command
        .args(["launch", "--duration", "300", "--rtf", "1", "--no-record"])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let launch = Process(child);
    // The launcher's four nodes; kill the action server among them.
    let nodes: Vec<(i32, String)> = until("the four node processes", 20, || {
        let children = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).ok()?;
        let nodes: Vec<(i32, String)> = children
            .split_whitespace()
            .filter_map(|c| {
                Some((c.parse().ok()?, std::fs::read_to_string(format!("/proc/{c}/cmdline")).ok()?))
            })
            .collect();
        (nodes.len() == 4).then_some(nodes)
    });
    let server = nodes.iter().find(|(_, cmd)| cmd.contains("\0action_server\0")).expect("an action server").0;
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(server, libc::SIGKILL) };
    let mut launch = launch;
    let status = launch.0.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(launch.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(!status.success(), "the launcher must fail when a node dies");
    assert!(stderr.contains("node action_server died with signal 9"), "{stderr}");
    // It stopped (and reaped) the other nodes too.
    for (node, cmd) in &nodes {
        assert!(!std::path::Path::new(&format!("/proc/{node}")).exists(), "left running: {cmd:?}");
    }
}

#[test]
fn nodes_started_from_the_params_file_run_an_episode() {
    let domain = domain(3);
    let root = env!("CARGO_MANIFEST_DIR");
    let params = format!("{root}/launch_scripts/params.yaml");
    let mut node = test_node(domain, "params_observer");
    let mut subs = Vec::new();
    for uav in 0..2 {
        subs.push(subscribe_all::<LearningTelemetry>(&mut node, &format!("/uav_{uav}/telemetry")));
    }
    let with = |program: &str, name: &str, extra: &[&str]| {
        let mut args =
            vec!["-r".to_owned(), format!("__node:={name}"), "--params-file".into(), params.clone()];
        args.extend(extra.iter().map(|s| s.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        node_process(domain, program, &args)
    };
    let _server = with("action_server", "action_server", &[]);
    let _c0 = with("uav_controller", "uav_controller_0", &[]);
    let _c1 = with("uav_controller", "uav_controller_1", &[]);
    let mut physics = with("physics", "physics", &["-p", "real_time_factor:=8.0", "-p", "duration_s:=24.0"]);
    // Readers are polled all along: a ros2-client reader left alone for
    // seconds was seen to lose samples.
    let mut seen = [Vec::new(), Vec::new()];
    let status = loop {
        for (u, sub) in subs.iter().enumerate() {
            drain(sub, &mut seen[u]);
        }
        if let Some(status) = physics.0.try_wait().unwrap() {
            break status;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success());
    // The last decisions' telemetry may still be on its way.
    until("4 decisions of each UAV", 10, || {
        for (u, sub) in subs.iter().enumerate() {
            drain(sub, &mut seen[u]);
        }
        seen.iter().all(|s| s.len() >= 4).then_some(())
    });
    for seen in &seen {
        assert!(seen.iter().all(|m| m.algorithm == "q_htn"), "from params.yaml");
    }
}

#[test]
#[cfg_attr(not(feature = "python-peers"), ignore = "needs python3: bash tests/run.sh")]
fn the_ros_2_launch_file_is_valid_python() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new("python3")
        .args(["-c", "import ast, sys; ast.parse(open(sys.argv[1]).read())"])
        .arg(format!("{root}/launch_scripts/perpetua.launch.py"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_killed_recorder_leaves_a_readable_bag_that_recover_completes() {
    let domain = domain(4);
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = dir.path().join("live");
    let mut recorder = start(domain, &["record", "--out", bag_dir.to_str().unwrap(), "--uavs", "1"]);
    let _physics =
        node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", "real_time_factor:=1.0"]);
    // Killed once its flushed chunks hold 3 s of /clock.
    until("3 s of /clock in the live recording", 60, || {
        let live = perpetua_graph::bag::read(&bag_dir).ok()?;
        let clock = live.topics.iter().position(|t| t.name == "/clock")?;
        let stamps = live.messages.iter().filter(|m| m.0 == clock).map(|m| m.1);
        let (first, last) = stamps.fold((u64::MAX, 0), |(a, b), t| (a.min(t), b.max(t)));
        (last > first && last - first >= 3_000_000_000).then_some(())
    });
    let killed_at =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    unsafe { libc::kill(recorder.0.id() as i32, libc::SIGKILL) };
    let _ = recorder.0.wait();
    let torn = perpetua_graph::bag::read(&bag_dir).unwrap();
    assert!(!torn.complete, "killed before it finished");
    let clock = torn.topics.iter().position(|t| t.name == "/clock").expect("/clock recorded");
    let last = torn.messages.iter().filter(|m| m.0 == clock).map(|m| m.1).max().unwrap();
    // Chunks are flushed every second: at most about a second is lost.
    assert!(killed_at - last < 1_600_000_000, "lost {} ms", (killed_at - last) / 1_000_000);
    let repaired = dir.path().join("repaired");
    let out = std::process::Command::new(perpetua())
        .args(["bag", "recover"])
        .arg(&bag_dir)
        .arg(&repaired)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fixed = perpetua_graph::bag::read(&repaired).unwrap();
    assert!(fixed.complete && fixed.messages.len() == torn.messages.len());
    // A live recording is stamped with receive times, and says so, torn
    // and recovered alike.
    let received = Some(perpetua_graph::bag::BagClock::Received);
    assert_eq!((torn.clock, fixed.clock), (received, received));
    let out = std::process::Command::new(perpetua()).args(["bag", "info"]).arg(&repaired).output().unwrap();
    let info = String::from_utf8_lossy(&out.stdout);
    assert!(info.contains(" (receive time, wall clock)") && !info.contains("simulated"), "{info}");

    // SIGTERM (and SIGINT, which the launch sends) finish the bag properly.
    let term_dir = dir.path().join("terminated");
    let mut recorder = start(domain, &["record", "--out", term_dir.to_str().unwrap(), "--uavs", "1"]);
    until("a flushed message in the second recording", 60, || {
        perpetua_graph::bag::read(&term_dir).ok().filter(|c| !c.messages.is_empty()).map(|_| ())
    });
    unsafe { libc::kill(recorder.0.id() as i32, libc::SIGTERM) };
    assert!(recorder.0.wait().unwrap().success());
    let finished = perpetua_graph::bag::read(&term_dir).unwrap();
    assert!(finished.complete && !finished.messages.is_empty());
    assert!(term_dir.join("metadata.yaml").is_file());
}

#[test]
fn a_replayed_bag_reaches_a_live_subscriber_with_the_same_messages() {
    let domain = domain(5);
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bags/sample_q_htn");
    let recorded = perpetua_graph::bag::read(&sample).unwrap();
    let mut node = test_node(domain, "replay_listener");
    let telemetry = subscribe_all::<LearningTelemetry>(&mut node, "/uav_0/telemetry");
    let bubbles = subscribe_all::<Bubbles>(&mut node, "/bubbles");
    let mut replay = start(domain, &["replay", sample.to_str().unwrap(), "--rate", "8"]);
    let (mut got_t, mut got_b) = (Vec::new(), Vec::new());
    let status = loop {
        drain(&telemetry, &mut got_t);
        drain(&bubbles, &mut got_b);
        if let Some(status) = replay.0.try_wait().unwrap() {
            break status;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success());
    drain(&telemetry, &mut got_t);
    drain(&bubbles, &mut got_b);
    let of = |topic: &str| recorded.topics.iter().position(|t| t.name == topic).unwrap();
    let want_t: Vec<LearningTelemetry> = recorded
        .messages
        .iter()
        .filter(|m| m.0 == of("/uav_0/telemetry"))
        .map(|m| perpetua_msgs::from_cdr(&m.2).unwrap())
        .collect();
    let want_b: Vec<Bubbles> = recorded
        .messages
        .iter()
        .filter(|m| m.0 == of("/bubbles"))
        .map(|m| perpetua_msgs::from_cdr(&m.2).unwrap())
        .collect();
    assert_eq!(got_t, want_t);
    assert_eq!(got_b, want_b);
}

#[test]
fn the_nodes_fly_an_episode_with_the_cyclone_service_mapping() {
    let domain = domain(1);
    let mut node = test_node(domain, "cyclone_mapping_observer");
    let telemetry: Vec<_> = (0..2)
        .map(|uav| subscribe_all::<LearningTelemetry>(&mut node, &format!("/uav_{uav}/telemetry")))
        .collect();
    let args = ["launch", "--duration", "20", "--rtf", "5", "--no-record", "--service-mapping", "cyclone"];
    let mut launch = start(domain, &args);
    let mut seen = [Vec::new(), Vec::new()];
    let status = until("the end of the launch", 60, || {
        for (u, sub) in telemetry.iter().enumerate() {
            drain(sub, &mut seen[u]);
        }
        launch.0.try_wait().unwrap()
    });
    assert!(status.success());
    // Every decision is a goal the action server accepted through the
    // cyclone request/reply convention; the last ones' telemetry may still
    // be on its way.
    until("5 decisions of each UAV", 10, || {
        for (u, sub) in telemetry.iter().enumerate() {
            drain(sub, &mut seen[u]);
        }
        seen.iter().all(|s| s.len() >= 5).then_some(())
    });
}

#[test]
fn the_nodes_stamp_each_decisions_steps_in_the_order_a_decision_takes_them() {
    // `perpetua bench --dds` lines up these stamps; any launch keeps them
    // when PERPETUA_HOP_TRACE names a directory.
    use perpetua_ros::hop_trace::{self, Step};
    let domain = domain(7);
    let stamps_dir = tempfile::tempdir().unwrap();
    let mut command = std::process::Command::new(perpetua());
    command
        .args(["launch", "--duration", "30", "--lockstep", "--algorithm", "q", "--no-record"])
        .env(hop_trace::ENV, stamps_dir.path());
    let mut launch = spawn_on(command, domain, "LOCALHOST");
    let status = until("the end of the launch", 60, || launch.0.try_wait().unwrap());
    assert!(status.success(), "perpetua launch failed: {status}");

    // Written as each node left: the physics, the action server and both
    // controllers.
    let stamps = hop_trace::read_dir(stamps_dir.path()).unwrap();
    for step in Step::ALL {
        assert!(stamps.iter().any(|s| s.step == step), "no {step:?} stamped");
    }
    let decisions = hop_trace::decisions(&stamps);
    assert!(decisions.len() >= 10, "{} decisions lined up", decisions.len());
    for d in &decisions {
        // Each step follows the one before it, across the processes: the
        // steps add up to the whole, none cut short at zero.
        let steps = [d.pose, d.server_result, d.result, d.decide, d.goal, d.server_setpoint, d.setpoint];
        let sum: f64 = steps.iter().sum();
        assert!((sum - d.total).abs() < 0.01 && d.total > 0.0, "{d:?}");
    }
}
