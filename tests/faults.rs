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
    for (signal, ignore_sigint) in
        [(libc::SIGTERM, false), (libc::SIGINT, false), (libc::SIGINT, true)].into_iter()
    {
        // One domain for the three rounds, one after another: each round waits
        // for its node to have left the graph.
        let d = domain(0);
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
    use ros2_client::dds::rustdds::{DomainParticipantStatusEvent as Event, StatusEvented as _};
    let d = domain(4);
    // Its participant tells how the nodes' participants leave, for the
    // message if their publishers stay.
    let (observer, participant) = common::test_node_and_participant(d, "observer");
    let status = participant.status_listener();
    let mut launcher = start(d, &["launch", "--duration", "600", "--no-record"]);
    // A topic of each node: the physics, the action server, the controllers.
    let watched = ["/uav_0/pose", "/uav_0", "/uav_0/telemetry", "/uav_1/telemetry"];
    until("the four nodes' publishers", 60, || {
        watched.iter().all(|t| observer.publisher_count(t) >= 1).then_some(())
    });
    // Their writers, as DDS names them (`rt` and the ROS name): any other
    // than the launch's is a participant of some other process on this
    // domain.
    let writers = || -> Vec<String> {
        participant
            .discovered_writers()
            .iter()
            .filter(|w| {
                w.publication_topic_data.topic_name.strip_prefix("rt").is_some_and(|t| watched.contains(&t))
            })
            .map(|w| {
                format!(
                    "{} from {:?}",
                    w.publication_topic_data.topic_name, w.writer_proxy.remote_writer_guid.prefix
                )
            })
            .collect()
    };
    let launched = writers();
    let pid = launcher.0.id();
    let children: Vec<u32> = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap()
        .split_whitespace()
        .map(|p| p.parse().unwrap())
        .collect();
    assert_eq!(children.len(), 4, "the launcher's children: {children:?}");
    // Taken as they come: the status channel is bounded, and the
    // discovery of four nodes' endpoints fills it.
    let lost = std::cell::RefCell::new(Vec::new());
    let take_lost = || {
        while let Some(e) = status.try_recv_status() {
            if let Event::ParticipantLost { id, reason } = e {
                lost.borrow_mut().push(format!("{id:?}: {reason:?}"));
            }
        }
    };
    take_lost();
    lost.borrow_mut().clear();
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    launcher.0.wait().unwrap();
    until("the launcher's nodes to end", 15, || {
        take_lost();
        children.iter().all(|&c| ended(c)).then_some(())
    });
    // `publisher_count` reads the same discovered writers. A node that
    // left without its disposes stays listed until its lease (7.5 s) runs
    // out (it did when RustDDS's discovery thread held the participant as
    // the node let go of it: patches/rustdds, the SPDP announcement).
    common::until_explained(
        "their publishers to leave the graph",
        5,
        || {
            take_lost();
            writers().is_empty().then_some(())
        },
        || {
            take_lost();
            format!(
                ": still {:?}; the launch's were {launched:?}; participants lost meanwhile: {:?}",
                writers(),
                lost.borrow()
            )
        },
    );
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

#[test]
fn in_lockstep_an_episode_whose_controllers_were_killed_and_restarted_is_the_uninterrupted_one() {
    use perpetua_msgs::perpetua_msgs::msg::LearningTelemetry;
    // The DDS engine runs episode 0 on this domain and episode 1 on the next.
    let _turn = DOMAIN_7.lock().unwrap_or_else(|e| e.into_inner());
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
        common::episodes_without_unobserved(&dds_out.join("episodes.csv")),
        common::episodes_without_unobserved(&inproc_out.join("episodes.csv"))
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

/// What an observer of one UAV's topics saw: telemetry and reward messages,
/// each counted once (a restarted node may publish its last one again).
#[derive(Default)]
struct Seen {
    telemetry: Vec<perpetua_msgs::perpetua_msgs::msg::LearningTelemetry>,
    rewards: Vec<perpetua_msgs::perpetua_msgs::msg::RewardCollected>,
    repeated_telemetry: usize,
    repeated_rewards: usize,
}

/// Takes what `sub` has into `kept`, each message once by its number
/// (`number` rises by one per message); one seen again is counted in
/// `repeated`.
fn take_once<M: serde::de::DeserializeOwned + 'static>(
    sub: &ros2_client::Subscription<M>,
    kept: &mut Vec<M>,
    repeated: &mut usize,
    number: impl Fn(&M) -> u64,
) {
    while let Ok(Some((m, _))) = sub.take() {
        if kept.last().is_none_or(|l| number(&m) > number(l)) {
            kept.push(m);
        } else {
            *repeated += 1;
        }
    }
}

fn stamp(t: &perpetua_msgs::builtin_interfaces::msg::Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nanosec) * 1e-9
}

impl Seen {
    /// Conservation (issue 12): every pop's message came (totals 1, 2, ...
    /// without a gap), and the rewards the controller learned from plus
    /// those of its move still in flight (pops after its last decision)
    /// are the server's total. Returns (total, in flight).
    fn conserved(&self, uav: usize) -> (u32, u32) {
        let totals: Vec<u32> = self.rewards.iter().map(|r| r.total).collect();
        let total = totals.last().copied().unwrap_or(0);
        assert_eq!(totals, (1..=total).collect::<Vec<_>>(), "UAV {uav}: a pop's message is missing");
        let last = self.telemetry.last().expect("decisions");
        let decided_at = stamp(&last.header.stamp);
        let in_flight = self.rewards.iter().filter(|r| stamp(&r.header.stamp) > decided_at).count() as u32;
        assert_eq!(
            last.pops + in_flight,
            total,
            "UAV {uav}: learned from {} rewards, {in_flight} in flight, the server credited {total}",
            last.pops
        );
        (total, in_flight)
    }
}

/// What is done to a node.
#[derive(Debug, Clone, Copy)]
enum Fault {
    /// SIGSTOP, then SIGCONT this many seconds later.
    Stop(u64),
    /// SIGKILL; the launcher starts it again.
    Kill,
}

/// Runs `perpetua launch --respawn` at real-time factor `rtf` for
/// `duration` simulated seconds, with `faults` (simulated time, node,
/// fault) in turn; after each, the episode must go on
/// where it was (its clock not back, both UAVs deciding again with their
/// counts going on); at the end, every reward conserved and every
/// decision's telemetry there once.
fn run_with_faults(d: u16, rtf: &str, duration: f64, faults: &[(f64, &str, Fault)]) {
    use perpetua_msgs::perpetua_msgs::msg::{LearningTelemetry, RewardCollected};
    use perpetua_msgs::rosgraph_msgs::msg::Clock;
    let mut observer = test_node(d, "fault_observer");
    let telemetry: Vec<_> = (0..2)
        .map(|u| subscribe_all::<LearningTelemetry>(&mut observer, &format!("/uav_{u}/telemetry")))
        .collect();
    let rewards: Vec<_> = (0..2)
        .map(|u| subscribe_all::<RewardCollected>(&mut observer, &format!("/uav{u}_reward_collected")))
        .collect();
    let clock_type = perpetua_msgs::ros2::message_type_name::<Clock>();
    let clock_topic =
        observer.create_topic(&common::name("/clock"), clock_type, &common::volatile(10)).unwrap();
    let clock = observer.create_subscription::<Clock>(&clock_topic, Some(common::volatile(10))).unwrap();
    let duration_arg = format!("{duration:?}");
    let mut launch =
        start(d, &["launch", "--respawn", "--rtf", rtf, "--duration", &duration_arg, "--no-record"]);
    let pid = launch.0.id();
    let mut seen = [Seen::default(), Seen::default()];
    let mut t = 0.0f64;
    let poll = |seen: &mut [Seen; 2], t: &mut f64| {
        for u in 0..2 {
            let s = &mut seen[u];
            take_once(&telemetry[u], &mut s.telemetry, &mut s.repeated_telemetry, |m| m.decisions);
            take_once(&rewards[u], &mut s.rewards, &mut s.repeated_rewards, |m| u64::from(m.total));
        }
        while let Ok(Some((c, _))) = clock.take() {
            *t = t.max(stamp(&c.clock));
        }
    };
    for &(at, node, fault) in faults {
        let needle = format!("__node:={node}");
        let target = until(&format!("t = {at} s and {node}"), 90, || {
            poll(&mut seen, &mut t);
            (t >= at).then(|| children_with(pid, &needle)).filter(|c| c.len() == 1)
        })[0];
        let decisions_before: Vec<u64> =
            seen.iter().map(|s| s.telemetry.last().map_or(0, |m| m.decisions)).collect();
        match fault {
            Fault::Stop(secs) => {
                unsafe { libc::kill(target, libc::SIGSTOP) };
                let stopped = Instant::now();
                while stopped.elapsed() < Duration::from_secs(secs) {
                    poll(&mut seen, &mut t);
                    std::thread::sleep(Duration::from_millis(10));
                }
                unsafe { libc::kill(target, libc::SIGCONT) };
            }
            Fault::Kill => {
                unsafe { libc::kill(target, libc::SIGKILL) };
                until(&format!("{node} started again"), 30, || {
                    poll(&mut seen, &mut t);
                    let now = children_with(pid, &needle);
                    (now.len() == 1 && now[0] != target).then_some(())
                });
            }
        }
        // The episode goes on where it was: simulated time did not start
        // again from 0, and both UAVs decide again, their counts going on.
        let t_then = t;
        let resumed = until(&format!("both UAVs deciding again after {node}"), 60, || {
            poll(&mut seen, &mut t);
            let decisions: Vec<u64> =
                seen.iter().map(|s| s.telemetry.last().map_or(0, |m| m.decisions)).collect();
            (decisions.iter().zip(&decisions_before).all(|(now, then)| now > then)).then_some(decisions)
        });
        assert!(t >= t_then, "{node}: the clock went back from {t_then} to {t}");
        eprintln!("{fault:?} of {node} at t = {at} s: at t = {t:.2} s decisions {resumed:?}");
    }
    // Polled all along: a reader left alone for seconds loses samples.
    let status = until("the end of the episode", 120, || {
        poll(&mut seen, &mut t);
        launch.0.try_wait().unwrap()
    });
    assert!(status.success(), "the launch with its faults: {status:?}");
    poll(&mut seen, &mut t);
    assert!(t >= duration - 0.1, "the episode ran to its end: t = {t}");
    for (u, s) in seen.iter().enumerate() {
        let (total, in_flight) = s.conserved(u);
        eprintln!(
            "UAV {u}: {total} pops, {in_flight} in flight at the end; {} decisions; seen again: {} telemetry, {} rewards",
            s.telemetry.len(),
            s.repeated_telemetry,
            s.repeated_rewards
        );
        // Decisions counted on through the restarts: one message each.
        let counts: Vec<u64> = s.telemetry.iter().map(|m| m.decisions).collect();
        assert_eq!(
            counts,
            (1..=counts.len() as u64).collect::<Vec<_>>(),
            "UAV {u}: a decision's telemetry is missing"
        );
    }
}

#[test]
fn each_node_killed_or_stopped_in_turn_goes_on_with_the_episode_and_every_reward_counted() {
    // SIGSTOP of a controller for 5 s (20 s of simulated time go by), then
    // SIGKILL of the other controller, of the action server and of the
    // physics, each started again by the launcher.
    let faults = [
        (5.0, "uav_controller_1", Fault::Stop(5)),
        (30.0, "uav_controller_0", Fault::Kill),
        (42.0, "action_server", Fault::Kill),
        (54.0, "physics", Fault::Kill),
    ];
    run_with_faults(domain(3), "4", 80.0, &faults);
}

#[test]
fn a_controller_stopped_past_its_lease_is_matched_and_answered_again() {
    // 15 s, twice the 7.5 s lease a node announces: its peers drop it, and
    // it drops them, before it goes on. RustDDS restored a returning
    // participant's endpoints in its discovery database but matched only
    // its built-in ones again, so the action server no longer heard the
    // controller's requests (patches/rustdds/README.perpetua.md).
    run_with_faults(domain(2), "4", 120.0, &[(5.0, "uav_controller_0", Fault::Stop(15))]);
}

#[test]
fn a_chaos_run_of_ten_random_kills_in_one_episode_loses_nothing() {
    // Random nodes at random times, from a seed that is printed: a failure
    // is run again with the same faults.
    let seed: u64 = std::env::var("PERPETUA_CHAOS_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(12);
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = move || {
        // xorshift64*
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    };
    let nodes = ["uav_controller_0", "uav_controller_1", "action_server", "physics"];
    let mut at = 4.0;
    let faults: Vec<(f64, &str, Fault)> = (0..10)
        .map(|_| {
            at += 6.0 + (next() % 600) as f64 / 100.0;
            at = (at * 100.0_f64).round() / 100.0;
            (at, nodes[(next() % 4) as usize], Fault::Kill)
        })
        .collect();
    eprintln!("chaos seed {seed}: {faults:?}");
    run_with_faults(domain(1), "4", at + 20.0, &faults);
}

/// Domain 7 is the lockstep test's second episode's and the recorder test's: one at a time.
static DOMAIN_7: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn a_killed_recorder_is_started_again_into_a_bag_of_its_own_and_both_bags_read() {
    let _turn = DOMAIN_7.lock().unwrap_or_else(|e| e.into_inner());
    let d = domain(7);
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("episode");
    let bag_arg = bag.display().to_string();
    let mut launch =
        start(d, &["launch", "--respawn", "--rtf", "4", "--duration", "40", "--record", &bag_arg]);
    let pid = launch.0.id();
    let recorder = until("the recorder", 30, || children_with(pid, "record").first().copied());
    // It has written a chunk of its bag: messages that a recover must keep.
    let first = bag.join("episode_0.mcap");
    until("the first bag's first chunk", 60, || {
        perpetua_graph::bag::read(&bag).ok().filter(|c| !c.messages.is_empty()).map(|_| ())
    });
    unsafe { libc::kill(recorder, libc::SIGKILL) };
    until("the recorder started again", 30, || {
        let now = children_with(pid, "record");
        (now.len() == 1 && now[0] != recorder).then_some(())
    });
    let status = until("the end of the episode", 120, || launch.0.try_wait().unwrap());
    assert!(status.success(), "the launch whose recorder was killed: {status:?}");
    // The second bag is complete; the first, torn by the kill, recovers.
    let second = dir.path().join("episode.1");
    let info = Command::new(common::perpetua()).arg("bag").arg("info").arg(&second).output().unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.status.success(),
        "bag info {}: {text}{}",
        second.display(),
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(text.contains("/uav_0/telemetry"), "{text}");
    let recovered = dir.path().join("recovered");
    let out = Command::new(common::perpetua())
        .arg("bag")
        .arg("recover")
        .arg(&first)
        .arg(&recovered)
        .output()
        .unwrap();
    assert!(out.status.success(), "bag recover {}: {}", bag.display(), String::from_utf8_lossy(&out.stderr));
    let kept = perpetua_graph::bag::read(&recovered).unwrap();
    assert!(kept.complete && !kept.messages.is_empty(), "the killed recorder's messages are kept");
}
