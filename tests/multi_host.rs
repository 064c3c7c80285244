//! The graph across hosts: three network namespaces made by the test (and
//! removed by it), joined by veth links to a bridge, with ROS 2's SUBNET
//! discovery range instead of the loopback-only setting. Physics, action
//! server and a recorder run on the first host, each UAV controller on a
//! host of its own. One controller's link is cut for a few seconds and
//! restored: the graph goes on without it and takes it back.
//!
//! The namespaces have no link to the machine's own network: nothing the
//! nodes send can leave them.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use common::*;
use perpetua_graph::bag;

fn ip_program() -> &'static str {
    ["/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip"].into_iter().find(|p| Path::new(p).exists()).unwrap_or("ip")
}

/// Runs `ip <args>`, panicking with what it said if it fails.
fn ip(args: &[&str]) {
    let out = Command::new(ip_program())
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("`ip` (iproute2) cannot be run: {e}; tests/run.sh installs it"));
    assert!(
        out.status.success(),
        "ip {}: {}(this test makes network namespaces: it needs root, or CAP_NET_ADMIN, and iproute2)",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Network namespaces that are deleted (with their links) when dropped.
struct Hosts(Vec<String>);

impl Hosts {
    /// A hub (with a bridge at 10.77.0.1) and `spokes` hosts, each joined
    /// to the bridge by a veth link (`spoke<k>` at 10.77.0.1<k+1>, the hub
    /// end named `hub<k>`).
    fn star(spokes: usize) -> Self {
        let tag = std::process::id();
        let mut names = vec![format!("perpetua{tag}hub")];
        names.extend((0..spokes).map(|k| format!("perpetua{tag}h{k}")));
        // Left over by a killed run of this process id: start afresh.
        for n in &names {
            let _ = Command::new(ip_program()).args(["netns", "del", n]).stderr(Stdio::null()).status();
        }
        let mut hosts = Hosts(Vec::new());
        for n in &names {
            ip(&["netns", "add", n]);
            hosts.0.push(n.clone());
            ip(&["-n", n, "link", "set", "lo", "up"]);
        }
        let hub = names[0].as_str();
        ip(&["-n", hub, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0"]);
        ip(&["-n", hub, "addr", "add", "10.77.0.1/24", "dev", "br0"]);
        ip(&["-n", hub, "link", "set", "br0", "up"]);
        // Discovery is multicast: route it to the link, there is no default route.
        ip(&["-n", hub, "route", "add", "224.0.0.0/4", "dev", "br0"]);
        for (k, spoke) in names[1..].iter().enumerate() {
            let (hub_end, spoke_end) = (format!("hub{k}"), format!("spoke{k}"));
            ip(&[
                "-n", hub, "link", "add", &hub_end, "type", "veth", "peer", "name", &spoke_end, "netns",
                spoke,
            ]);
            ip(&["-n", hub, "link", "set", &hub_end, "master", "br0", "up"]);
            ip(&["-n", spoke, "addr", "add", &format!("10.77.0.1{}/24", k + 1), "dev", &spoke_end]);
            ip(&["-n", spoke, "link", "set", &spoke_end, "up"]);
            ip(&["-n", spoke, "route", "add", "224.0.0.0/4", "dev", &spoke_end]);
        }
        hosts
    }

    /// Sets spoke `k`'s link (its hub end) up or down.
    fn link(&self, k: usize, up: bool) {
        ip(&["-n", &self.0[0], "link", "set", &format!("hub{k}"), if up { "up" } else { "down" }]);
    }

    /// Starts `perpetua <args>` on host `host` (0: the hub), with SUBNET
    /// discovery.
    fn start(&self, host: usize, domain: u16, args: &[&str]) -> Process {
        let mut command = Command::new(ip_program());
        command.args(["netns", "exec", &self.0[host]]).arg(perpetua()).args(args);
        spawn_on(command, domain, "SUBNET")
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.0 {
            let _ = Command::new(ip_program()).args(["netns", "del", n]).status();
        }
    }
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

#[test]
fn the_graph_runs_across_hosts_and_resumes_after_a_link_is_cut() {
    let domain = domain(0);
    let hosts = Hosts::star(2);
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = dir.path().join("hub");
    let bag_arg = bag_dir.to_str().unwrap();
    let params = format!("{}/launch_scripts/params.yaml", env!("CARGO_MANIFEST_DIR"));
    let node = |host: usize, program: &str, name: &str, extra: &[&str]| {
        let mut args =
            vec!["node", program, "--ros-args", "-r", &format!("__node:={name}"), "--params-file", &params]
                .into_iter()
                .map(str::to_owned)
                .collect::<Vec<_>>();
        args.extend(extra.iter().map(|s| s.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        hosts.start(host, domain, &args)
    };
    let recorder = hosts.start(0, domain, &["record", "--out", bag_arg]);
    let server = node(0, "action_server", "action_server", &[]);
    let c0 = node(1, "uav_controller", "uav_controller_0", &[]);
    let c1 = node(2, "uav_controller", "uav_controller_1", &[]);
    std::thread::sleep(Duration::from_secs(1));
    // 40 simulated seconds at twice real time.
    let mut physics =
        node(0, "physics", "physics", &["-p", "real_time_factor:=2.0", "-p", "duration_s:=40.0"]);

    std::thread::sleep(Duration::from_secs(7));
    let cut = now_ns();
    hosts.link(1, false);
    std::thread::sleep(Duration::from_secs(4));
    hosts.link(1, true);
    let restored = now_ns();

    let status = until("the end of the episode", 60, || physics.0.try_wait().unwrap());
    assert!(status.success(), "physics: {status:?}");
    std::thread::sleep(Duration::from_millis(500));
    drop((c0, c1, server));
    // SIGINT: the recorder finishes its bag.
    drop(recorder);

    let contents = bag::read(&bag_dir).expect("the hub's bag");
    assert!(contents.complete);
    let times = |topic: &str| -> Vec<u64> {
        let i = contents.topics.iter().position(|t| t.name == topic);
        let i = i.unwrap_or_else(|| panic!("{topic} not in the bag: {:?}", contents.topics));
        contents.messages.iter().filter(|m| m.0 == i).map(|m| m.1).collect()
    };
    let s = |ns: u64| ns as f64 * 1e-9;
    let cut_window = |t: &u64| *t > cut + 500_000_000 && *t < restored;
    for uav in 0..2 {
        // Telemetry comes from the controller's host; setpoints are the
        // hub's answer to the move goals that controller sent.
        let telemetry = times(&format!("/uav_{uav}/telemetry"));
        let setpoints = times(&format!("/uav_{uav}/setpoint"));
        let before = telemetry.iter().filter(|&&t| t < cut).count();
        let during = telemetry.iter().filter(|t| cut_window(t)).count();
        let after = telemetry.iter().filter(|&&t| t > restored + 2_000_000_000).count();
        let goals_during = setpoints.iter().filter(|t| cut_window(t)).count();
        let goals_after = setpoints.iter().filter(|&&t| t > restored + 2_000_000_000).count();
        eprintln!(
            "UAV {uav}: decisions {before} before the cut, {during} during, {after} from 2 s after; \
             goals {goals_during} during, {goals_after} after (cut {:.1}..{:.1} s)",
            s(cut),
            s(restored)
        );
        assert!(before >= 3, "UAV {uav}: {before} decisions reached the hub before the cut");
        assert!(after >= 3, "UAV {uav}: {after} decisions reached the hub after the link came back");
        assert!(goals_after >= 3, "UAV {uav}: {goals_after} goals after the link came back");
        if uav == 1 {
            assert_eq!((during, goals_during), (0, 0), "UAV 1's link was down");
        } else {
            assert!(during >= 1 && goals_during >= 1, "UAV 0 kept flying while UAV 1 was cut off");
        }
    }
    let rewards: usize = (0..2).map(|u| times(&format!("/uav{u}_reward_collected")).len()).sum();
    assert!(rewards >= 1, "no bubble popped in 40 s");
}
