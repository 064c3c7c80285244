//! Faults survived: a node stopped by SIGTERM or SIGINT (also when it
//! started with SIGINT ignored, as a script's background job does) leaves
//! the graph at once, and the nodes of `perpetua launch` die with it
//! whatever kills it.

mod common;

use std::os::unix::process::CommandExt;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{domain, node_process, spawn_on, start, test_node, until, Process};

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
