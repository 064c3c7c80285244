//! Cyclone DDS (Python cyclonedds, types generated from msgs/) as an
//! independent ROS 2 peer of the graph, on loopback: it decodes the state
//! and reward topics, the physics follows the /clock it publishes, and it
//! calls the bubble services and the move action with rmw_cyclonedds's
//! request/reply convention.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

use common::*;

/// Cyclone DDS bound to loopback only: its `lo` interface, no multicast beyond it.
const CYCLONE_LOOPBACK: &str = r#"<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex>
    <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <Peers><Peer Address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"#;

/// Runs the Cyclone peer in `mode` on `domain`, with the loopback
/// configuration.
fn peer(domain: u16, mode: &str, seconds: &str) -> Output {
    peer_with(domain, mode, seconds, &[])
}

/// The same, with more arguments for the mode.
fn peer_with(domain: u16, mode: &str, seconds: &str, more: &[&str]) -> Output {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("cyclone.xml");
    std::fs::write(&config, CYCLONE_LOOPBACK).unwrap();
    Command::new(python())
        .arg(root.join("tests/python/cyclone_peer.py"))
        .arg(root.join("msgs"))
        .args([mode, seconds])
        .args(more)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("CYCLONEDDS_URI", format!("file://{}", config.display()))
        .output()
        .expect("python runs")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("the peer prints JSON")
}

#[test]
fn a_cyclone_peer_decodes_the_state_and_reward_topics() {
    let domain = domain(0);
    let _launch = start(domain, &["launch", "--duration", "40", "--rtf", "4", "--no-record"]);
    let got = json(&peer(domain, "listen", "9"));
    for u in 0..2 {
        let states = got["states"][u].as_array().unwrap();
        assert!(states.len() >= 20, "UAV {u}: {} states", states.len());
        for s in states {
            assert_eq!(s["uav_id"], u);
            assert_eq!(s["time_rewards"].as_array().unwrap().len(), 3);
            assert!(s["time_rewards"]
                .as_array()
                .unwrap()
                .iter()
                .all(|v| [0, 2, 3].contains(&v.as_u64().unwrap())));
            assert!(s["direction"].as_u64().unwrap() <= 4 && s["state_index"].as_u64().unwrap() < 1080);
            let w = s["waypoint"].as_array().unwrap();
            assert!(
                [-2.0, -1.0].contains(&w[0].as_f64().unwrap())
                    && [2.0, 3.0].contains(&w[2].as_f64().unwrap())
            );
        }
        let totals: Vec<u64> =
            got["rewards"][u].as_array().unwrap().iter().map(|r| r["total"].as_u64().unwrap()).collect();
        assert_eq!(totals, (1..=totals.len() as u64).collect::<Vec<_>>(), "UAV {u}: one message per pop");
    }
    let pops: usize = (0..2).map(|u| got["rewards"][u].as_array().unwrap().len()).sum();
    assert!(pops >= 1, "no pop decoded in 9 s");
}

#[test]
fn the_physics_follows_a_clock_published_by_cyclone() {
    let domain = domain(1);
    let _physics =
        node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", "clock_source:=external"]);
    let got = json(&peer(domain, "clock", "6"));
    let published = got["published_up_to"].as_f64().unwrap();
    let stamps: Vec<f64> =
        got["pose_stamps"].as_array().unwrap().iter().map(|s| s.as_f64().unwrap()).collect();
    assert!(stamps.len() > 50, "{} poses", stamps.len());
    let latest = stamps.iter().copied().fold(0.0, f64::max);
    assert!(
        latest > published / 2.0 && latest <= published + 1e-6,
        "poses up to {latest} s for a clock at {published} s"
    );
}

#[test]
fn a_cyclone_client_calls_the_bubble_services_with_the_cyclone_mapping() {
    let domain = domain(2);
    let _server = node_process(domain, "action_server", &["-p", "uavs:=1", "-p", "service_mapping:=cyclone"]);
    let _physics = node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]"]);
    let got = json(&peer(domain, "services", "0"));
    let r = got.as_array().unwrap();
    assert!(r.iter().all(|reply| !reply.is_null()), "a call got no reply: {got}");
    let ok = |i: usize| r[i]["success"].as_bool().unwrap();
    let msg = |i: usize| r[i]["status_message"].as_str().unwrap().to_owned();
    assert!(!ok(0) && msg(0).contains("no bubble named 'bubble_9'"), "{got}");
    assert!(ok(1), "{got}");
    assert!(!ok(2) && msg(2).contains("already popped"), "{got}");
    assert!(!ok(3) && msg(3).contains("not the registered place"), "{got}");
    assert!(ok(4), "{got}");
}

/// A server answers once its reply writer has matched the client's reply
/// reader, not before (as rmw_cyclonedds and rmw_fastrtps do, waiting up to
/// 100 ms): a client's endpoints are discovered one by one, so a request can
/// come before its reader is known, and a volatile reply written then would
/// never arrive. The ros2-client patch in `Server::send_response`. Without
/// it every attempt fails (the reply goes out a millisecond after the
/// request, 20 ms before the reader exists); with it an attempt fails only
/// if discovering the reader takes the rest of the 100 ms (a lost discovery
/// datagram, repaired at the writer's next heartbeat, does), so the test
/// makes up to three attempts, each a new client (a new participant).
#[test]
fn a_reply_waits_for_the_clients_reply_reader() {
    let domain = domain(6);
    let _server = node_process(domain, "action_server", &["-p", "uavs:=1", "-p", "service_mapping:=cyclone"]);
    let mut attempts = Vec::new();
    for _ in 0..3 {
        let got = json(&peer(domain, "late_reader", "0.02"));
        if got["reply"].as_str().is_some_and(|m| m.contains("no bubble named 'bubble_9'")) {
            return;
        }
        attempts.push(got);
    }
    panic!("no reply in three attempts: {attempts:?}");
}

#[test]
fn a_cyclone_client_sends_a_move_goal_through_the_action_services_and_topics() {
    let domain = domain(3);
    let _server = node_process(domain, "action_server", &["-p", "uavs:=1", "-p", "service_mapping:=cyclone"]);
    let _physics = node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]"]);
    let got = json(&peer(domain, "action", "0"));
    assert_eq!(got["rejected"]["accepted"], false, "{got}");
    assert_eq!(got["accepted"]["accepted"], true, "{got}");
    assert!(got["accepted"]["stamp"].as_f64().unwrap() >= 0.0, "{got}");
    // GoalStatus: 4 = STATUS_SUCCEEDED.
    let result = &got["result"];
    assert_eq!(result["status"], 4, "{got}");
    assert_eq!(result["success"], true, "{got}");
    assert_eq!(result["waypoint"], serde_json::json!([-2.0, 0.0, 3.0]), "{got}");
    assert!(result["message"].as_str().unwrap().starts_with("reached way-point (-2, 0, 3) in "), "{got}");
    // Feedback for the goals accepted (2, and 3 until it is canceled),
    // never for the rejected one; goal 2's within its one metre.
    let feedback = got["feedback"].as_array().unwrap();
    assert!(feedback.iter().any(|f| f["goal"] == 2), "no feedback for goal 2: {got}");
    for f in feedback {
        assert!(f["goal"] == 2 || f["goal"] == 3, "feedback for the accepted goals only: {got}");
        let d = f["distance_left"].as_f64().unwrap();
        assert!(f["goal"] != 2 || (0.0..1.2).contains(&d), "{f}");
    }
    // The status topic (transient-local) showed the goal executing and then
    // succeeded (STATUS_EXECUTING = 2).
    let statuses: Vec<i64> = got["status"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|a| a.as_array().unwrap().iter())
        .filter(|s| s[0] == 2)
        .map(|s| s[1].as_i64().unwrap())
        .collect();
    assert!(statuses.contains(&2) && statuses.last() == Some(&4), "statuses of goal 2: {statuses:?}");
    // CancelGoal: ERROR_UNKNOWN_GOAL_ID (2) for another goal's id, then
    // ERROR_NONE (0) with the goal canceling; its result STATUS_CANCELED (5).
    assert_eq!(
        got["cancels"],
        serde_json::json!([
            {"return_code": 2, "canceling": []},
            {"return_code": 0, "canceling": [3]},
        ]),
        "{got}"
    );
    assert_eq!(got["canceled_result"]["status"], 5, "{got}");
    assert_eq!(got["canceled_result"]["message"], "canceled", "{got}");
}

/// A convention ros2-client cannot serve: its built-in parameter services
/// always use the enhanced (rmw_fastrtps) mapping, whatever the node's
/// `service_mapping`, so `ros2 param` under rmw_cyclonedds gets no answer.
/// The call is refused cleanly: the node keeps running. If this test fails
/// because a reply came, ros2-client has learnt the convention: update the
/// docs/ros2.md.
#[test]
fn parameter_services_do_not_answer_the_cyclone_convention() {
    let domain = domain(4);
    let _physics = node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]"]);
    let got = json(&peer(domain, "parameters", "6"));
    assert!(got["requests"].as_u64().unwrap() >= 10, "{got}");
    assert_eq!(got["reply"], serde_json::Value::Null, "a Cyclone-convention reply: {got}");
    assert!(got["poses_after"].as_u64().unwrap() >= 10, "the physics stopped: {got}");
}

/// docs/ros2.md's `ros2 service call` and `ros2 action send_goal` lines, run
/// as those commands would under rmw_cyclonedds against the graph the
/// docs/ros2.md says to start for them: a drift between the guide and the
/// messages or nodes breaks this test.
#[test]
fn the_readmes_ros2_commands_work_against_the_graph() {
    let domain = domain(5);
    let _server = node_process(domain, "action_server", &["-p", "uavs:=1", "-p", "service_mapping:=cyclone"]);
    let _physics = node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]"]);
    let readme = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/ros2.md");
    let got = json(&peer_with(domain, "readme", "0", &[readme.to_str().unwrap()]));
    let lines = got.as_array().unwrap();
    let calls = lines.iter().filter(|l| l["line"].as_str().unwrap().contains("service call")).count();
    assert!(calls >= 2 && lines.len() >= calls + 2, "{got:#}");
    for l in lines {
        assert_eq!(l["ok"], true, "{l}");
    }
}
