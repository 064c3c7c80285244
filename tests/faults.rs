//! Faults survived: a node stopped by SIGTERM or SIGINT (also when it
//! started with SIGINT ignored, as a script's background job does) leaves
//! the graph at once, and the nodes of `perpetua launch` die with it
//! whatever kills it.

mod common;

use std::os::unix::process::CommandExt;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{domain, node_process, spawn_on, start, subscribe_all, test_node, until, Process};

/// Whether process `pid` has ended (gone, or a zombie not yet reaped).
fn ended(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        // pid (comm) state ...: the state follows the last ')'.
        Ok(stat) => stat.rsplit_once(')').is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
    }
}

/// Waits up to `secs` for `p` to exit and returns its status.
fn exit_status(p: &mut Process, secs: u64) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(status) = p.0.try_wait().unwrap() {
            return status;
        }
        assert!(Instant::now() < deadline, "the node did not exit within {secs} s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_node_leaves_the_graph_at_once_on_sigterm_and_on_sigint_even_if_it_started_ignoring_it() {
    for (k, (signal, ignore_sigint)) in
        [(libc::SIGTERM, false), (libc::SIGINT, false), (libc::SIGINT, true)].into_iter().enumerate()
    {
        let d = domain(k as u16);
        let observer = test_node(d, "observer");
        // The physics in lockstep publishes nothing until the action
        // server's readers come, but its publishers are in the graph.
        let mut node = if ignore_sigint {
            let mut command = Command::new(common::perpetua());
            command.args(["node", "physics", "--ros-args", "-p", "lockstep:=true"]);
            // SAFETY: signal() is async-signal-safe.
            unsafe {
                command.pre_exec(|| {
                    libc::signal(libc::SIGINT, libc::SIG_IGN);
                    Ok(())
                });
            }
            spawn_on(command, d, "LOCALHOST")
        } else {
            node_process(d, "physics", &["-p", "lockstep:=true"])
        };
        until("the physics' pose publisher", 30, || {
            (observer.publisher_count("/uav_0/pose") == 1).then_some(())
        });
        unsafe { libc::kill(node.0.id() as i32, signal) };
        let status = exit_status(&mut node, 10);
        assert!(status.success(), "signal {signal} (SIGINT ignored at start: {ignore_sigint}): {status:?}");
        // A participant that vanished without a word would be noticed only
        // when its lease ran out, tens of seconds later.
        until("the physics' publishers to leave the graph", 5, || {
            (observer.publisher_count("/uav_0/pose") == 0 && observer.publisher_count("/clock") == 0)
                .then_some(())
        });
    }
}

#[test]
fn the_nodes_of_a_launch_die_with_it_when_it_is_killed() {
    let d = domain(4);
    let observer = test_node(d, "observer");
    let mut launcher = start(d, &["launch", "--duration", "600", "--no-record"]);
    until("the four nodes' publishers", 60, || {
        let up = ["/uav_0/pose", "/uav_0", "/uav_0/telemetry", "/uav_1/telemetry"]
            .iter()
            .all(|t| observer.publisher_count(t) >= 1);
        up.then_some(())
    });
    let pid = launcher.0.id();
    let children: Vec<u32> = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap()
        .split_whitespace()
        .map(|p| p.parse().unwrap())
        .collect();
    assert_eq!(children.len(), 4, "the launcher's children: {children:?}");
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    launcher.0.wait().unwrap();
    until("the launcher's nodes to end", 15, || children.iter().all(|&c| ended(c)).then_some(()));
    until("their publishers to leave the graph", 5, || {
        (observer.publisher_count("/uav_0/pose") == 0 && observer.publisher_count("/uav_1/telemetry") == 0)
            .then_some(())
    });
}

#[test]
fn a_late_joiner_of_a_latched_topic_gets_its_last_sample_only() {
    // A node restarted mid-episode reads the graph's latched topics
    // (transient-local, depth 1) to learn where things are now. RustDDS
    // kept every sample not yet cleaned away (it cleans every 6 s) and
    // sent a late joiner all of them, oldest first, so a restarted
    // controller decided from states seconds old (patches/rustdds).
    use perpetua_msgs::geometry_msgs::msg::PointStamped;
    let d = domain(5);
    let mut publisher_node = test_node(d, "latched_publisher");
    let mut reader_node = test_node(d, "late_joiner");
    let latched = ros2_client::QosProfile::publisher_default()
        .durability(ros2_client::qos::Durability::TransientLocal)
        .history(ros2_client::qos::History::KeepLast { depth: 1 });
    let topic_type = perpetua_msgs::ros2::message_type_name::<PointStamped>();
    let t = publisher_node.create_topic(&common::name("/latched"), topic_type, &latched).unwrap();
    let publisher = publisher_node.create_publisher::<PointStamped>(&t, Some(latched.clone())).unwrap();
    // An early reader that takes every sample, so that they are acknowledged.
    let mut early_node = test_node(d, "early_reader");
    let early = subscribe_all::<PointStamped>(&mut early_node, "/latched");
    until("the early reader", 20, || (publisher.get_subscription_count(&publisher_node) > 0).then_some(()));
    let mut seen = Vec::new();
    for k in 1..=50 {
        let mut p = PointStamped::default();
        p.point.x = f64::from(k);
        publisher.publish(p).unwrap();
    }
    until("the early reader's last sample", 20, || {
        common::drain(&early, &mut seen);
        seen.last().is_some_and(|p: &PointStamped| p.point.x == 50.0).then_some(())
    });
    // A reader that would keep them all, to see what is sent.
    let late = subscribe_all::<PointStamped>(&mut reader_node, "/latched");
    let first = until("the late joiner's first sample", 20, || late.take().ok().flatten()).0;
    assert_eq!(first.point.x, 50.0, "the late joiner got an old sample first");
}

/// The process ids of `parent`'s children (of any of its threads) whose
/// command line holds `needle`.
fn children_with(parent: u32, needle: &str) -> Vec<i32> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{parent}/task")) else { return Vec::new() };
    tasks
        .flatten()
        .filter_map(|task| std::fs::read_to_string(task.path().join("children")).ok())
        .flat_map(|c| c.split_whitespace().filter_map(|p| p.parse::<i32>().ok()).collect::<Vec<_>>())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).split('\0').any(|arg| arg == needle))
        })
        .collect()
}

/// The rows of an episodes.csv but the two columns no topic carries
/// (off-target pops and failed moves).
fn observed_episodes(path: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> =
        (0..header.len()).filter(|&i| !["off_target_pops", "failed_moves"].contains(&header[i])).collect();
    text.lines()
        .map(|l| {
            let row: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| row[i]).collect::<Vec<_>>().join(",")
        })
        .collect()
}

#[test]
fn in_lockstep_an_episode_whose_controllers_were_killed_and_restarted_is_the_uninterrupted_one() {
    use perpetua_msgs::perpetua_msgs::msg::LearningTelemetry;
    // The DDS engine runs episode 0 on this domain and episode 1 on the next.
    let d = domain(6);
    let dir = tempfile::tempdir().unwrap();
    let points = "experiment.start_points=[[-2.0, 0.0, 2.0], [-2.0, 1.0, 2.0]]";
    let args = |engine: &str, out: &std::path::Path| {
        let mut a =
            vec!["experiment", "--engine", engine, "--algorithms", "q_htn", "--set", points, "--quiet"];
        a.extend(["--jobs", "1", "--out"]);
        a.push(out.to_str().unwrap());
        a.into_iter().map(str::to_owned).collect::<Vec<_>>()
    };
    let mut observer = test_node(d, "fault_observer");
    let telemetry = [
        subscribe_all::<LearningTelemetry>(&mut observer, "/uav_0/telemetry"),
        subscribe_all::<LearningTelemetry>(&mut observer, "/uav_1/telemetry"),
    ];
    let dds_out = dir.path().join("dds");
    let mut dds_args = args("dds", &dds_out);
    dds_args.push("--respawn".into());
    let mut experiment = start(d, &dds_args.iter().map(String::as_str).collect::<Vec<_>>());
    let pid = experiment.0.id();
    let mut decisions = [0u64; 2];
    // Killed in the middle of an episode that is running: UAV 0's
    // controller twice, UAV 1's once, each when its UAV has made this many
    // decisions (in lockstep the graph waits for the restarted one).
    for (uav, after) in [(0, 10), (1, 25), (0, 40)] {
        let node = format!("__node:=uav_controller_{uav}");
        let target = until(&format!("{after} decisions of UAV {uav}"), 60, || {
            for (u, sub) in telemetry.iter().enumerate() {
                while let Ok(Some((m, _))) = sub.take() {
                    decisions[u] = decisions[u].max(m.decisions);
                }
            }
            (decisions[uav] >= after).then(|| children_with(pid, &node)).filter(|c| c.len() == 1)
        });
        unsafe { libc::kill(target[0], libc::SIGKILL) };
        until(&format!("uav_controller_{uav} started again"), 30, || {
            let now = children_with(pid, &node);
            (now.len() == 1 && now[0] != target[0]).then_some(())
        });
    }
    let status = exit_status(&mut experiment, 120);
    assert!(status.success(), "the DDS experiment with restarts: {status:?}");
    let inproc_out = dir.path().join("inproc");
    let inproc_args = args("inproc", &inproc_out);
    assert!(start(d, &inproc_args.iter().map(String::as_str).collect::<Vec<_>>())
        .0
        .wait()
        .unwrap()
        .success());
    // The restarted controllers went on from their checkpoints: the same
    // decisions, learning and pops as without a fault.
    assert_eq!(
        observed_episodes(&dds_out.join("episodes.csv")),
        observed_episodes(&inproc_out.join("episodes.csv"))
    );
    let (a, b) = (
        std::fs::read_to_string(dds_out.join("timeseries.csv")).unwrap(),
        std::fs::read_to_string(inproc_out.join("timeseries.csv")).unwrap(),
    );
    for (i, (a, b)) in a.lines().zip(b.lines()).enumerate() {
        assert_eq!(a, b, "timeseries.csv line {}", i + 1);
    }
    assert_eq!(a.lines().count(), b.lines().count());
}
