//! ROS 2 Jazzy's own rclpy on rmw_fastrtps_cpp (the PyPI wheels, with
//! perpetua_msgs built by colcon; tests/run.sh installs both) against the
//! graph, on loopback: each test does what one `ros2` command of docs/ros2.md
//! does (ros2cli is rclpy underneath) through tests/python/rclpy_peer.py.

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::*;
use serde_json::Value;

/// The Jazzy venv's python on `domain`, with rmw_fastrtps_cpp on loopback
/// only and perpetua_msgs from the colcon build on its paths.
fn jazzy_python(domain: u16) -> Command {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let var = |name: &str, default: &str| {
        std::env::var(name).map(PathBuf::from).unwrap_or_else(|_| root.join(default))
    };
    let python = var("PERPETUA_JAZZY_PYTHON", ".venv-jazzy/bin/python");
    let msgs = var("PERPETUA_JAZZY_MSGS", "target/jazzy/install/perpetua_msgs");
    assert!(
        python.exists() && msgs.exists(),
        "{} or {} is missing: run `bash tests/run.sh`, which installs ROS 2 Jazzy and builds msgs/ with colcon",
        python.display(),
        msgs.display()
    );
    let venv = python.parent().unwrap().parent().unwrap();
    let mut command = Command::new(&python);
    command
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("FASTRTPS_DEFAULT_PROFILES_FILE", root.join("tests/python/fastdds_loopback.xml"))
        .env("AMENT_PREFIX_PATH", format!("{}:{}", venv.display(), msgs.display()))
        .env("PYTHONPATH", msgs.join("lib/python3.11/site-packages"))
        .env("LD_LIBRARY_PATH", format!("{}:{}", msgs.join("lib").display(), venv.join("lib").display()));
    command
}

/// Runs the rclpy peer in `mode` on `domain`; its JSON.
fn rclpy(domain: u16, mode: &str, seconds: u32, arg: &str) -> Value {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = jazzy_python(domain)
        .arg(root.join("tests/python/rclpy_peer.py"))
        .args([mode, &seconds.to_string(), arg])
        .output()
        .expect("the Jazzy venv's python runs");
    assert!(out.status.success(), "rclpy peer {mode}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("rclpy peer {mode} printed no JSON ({e}): {}", String::from_utf8_lossy(&out.stdout))
    })
}

/// The docs/graph.md's table: every topic, its type and its QoS (depth,
/// transient-local), as `ros2 topic echo` needs them.
const TOPICS: [(&str, &str, u32, bool); 18] = [
    ("/clock", "rosgraph_msgs/msg/Clock", 10, false),
    ("/uav_0/pose", "geometry_msgs/msg/PoseStamped", 10, false),
    ("/uav_1/pose", "geometry_msgs/msg/PoseStamped", 10, false),
    ("/uav_0/setpoint", "geometry_msgs/msg/PointStamped", 1, true),
    ("/uav_1/setpoint", "geometry_msgs/msg/PointStamped", 1, true),
    ("/uav_0", "perpetua_msgs/msg/UavState", 1, true),
    ("/uav_1", "perpetua_msgs/msg/UavState", 1, true),
    ("/uav0_reward_collected", "perpetua_msgs/msg/RewardCollected", 1000, true),
    ("/uav1_reward_collected", "perpetua_msgs/msg/RewardCollected", 1000, true),
    ("/bubbles", "perpetua_msgs/msg/Bubbles", 1, true),
    ("/markers", "visualization_msgs/msg/MarkerArray", 1, true),
    ("/uav_0/telemetry", "perpetua_msgs/msg/LearningTelemetry", 1000, true),
    ("/uav_1/telemetry", "perpetua_msgs/msg/LearningTelemetry", 1000, true),
    ("/tick_ack", "rosgraph_msgs/msg/Clock", 10, false),
    ("/uav_0/move/_action/status", "action_msgs/msg/GoalStatusArray", 1, true),
    ("/uav_0/move/_action/feedback", "perpetua_msgs/action/Move_FeedbackMessage", 10, false),
    ("/uav_1/move/_action/status", "action_msgs/msg/GoalStatusArray", 1, true),
    ("/uav_1/move/_action/feedback", "perpetua_msgs/action/Move_FeedbackMessage", 10, false),
];

/// Who publishes what (docs/graph.md's table).
fn publishers_of(node: &str) -> Vec<&'static str> {
    match node {
        "physics" => ["/clock", "/uav_0/pose", "/uav_1/pose"].to_vec(),
        "action_server" => {
            let mut v: Vec<&str> = ["/uav_0/setpoint", "/uav_1/setpoint", "/uav_0", "/uav_1"].to_vec();
            v.extend([
                "/uav0_reward_collected",
                "/uav1_reward_collected",
                "/bubbles",
                "/markers",
                "/tick_ack",
            ]);
            v.extend(TOPICS.iter().filter(|t| t.0.contains("/move/_action/")).map(|t| t.0));
            v
        }
        "uav_controller_0" => vec!["/uav_0/telemetry"],
        "uav_controller_1" => vec!["/uav_1/telemetry"],
        other => panic!("no node {other} in the docs/graph.md's table"),
    }
}

/// What each node subscribes to (docs/graph.md, "Subscriptions"; lockstep), sorted.
fn subscriptions_of(node: &str) -> Vec<&'static str> {
    match node {
        "physics" => vec!["/tick_ack", "/uav_0/setpoint", "/uav_1/setpoint"],
        "action_server" => vec!["/uav_0/pose", "/uav_1/pose"],
        "uav_controller_0" => {
            vec!["/uav_0", "/uav_0/move/_action/feedback", "/uav_0/move/_action/status", "/uav_1"]
        }
        "uav_controller_1" => {
            vec!["/uav_0", "/uav_1", "/uav_1/move/_action/feedback", "/uav_1/move/_action/status"]
        }
        other => panic!("no node {other} in docs/graph.md"),
    }
}

const NODES: [&str; 4] = ["physics", "action_server", "uav_controller_0", "uav_controller_1"];

fn type_of(topic: &str) -> &'static str {
    TOPICS.iter().find(|t| t.0 == topic).map(|t| t.1).unwrap()
}

#[test]
fn ros2_node_list_node_info_and_topic_list_t_see_the_graph_of_the_readme() {
    let domain = domain(0);
    let _launch = start(domain, &["launch", "--duration", "3000", "--lockstep", "--no-record"]);
    let services_of = |node: &str| -> Vec<String> {
        let mut v = vec![format!("/{node}/get_parameters")];
        if node == "action_server" {
            v.extend(["/add_model", "/delete_model"].map(String::from));
            v.extend((0..2).map(|u| format!("/uav_{u}/move/_action/send_goal")));
        }
        v
    };
    let expected: serde_json::Map<String, Value> = NODES
        .iter()
        .map(|n| {
            (n.to_string(), serde_json::json!({"publishers": publishers_of(n), "services": services_of(n), "subscriptions": subscriptions_of(n)}))
        })
        .collect();
    let got = rclpy(domain, "graph", 30, &Value::Object(expected).to_string());
    let nodes = got["nodes"].as_object().unwrap();
    for node in NODES {
        let info = &nodes.get(node).unwrap_or_else(|| panic!("ros2 node list lacks /{node}: {nodes:?}"));
        for topic in publishers_of(node) {
            let types = &info["publishers"][topic];
            assert_eq!(types, &Value::from(vec![type_of(topic)]), "ros2 node info /{node}: {topic}: {info}");
        }
        // every node has its parameter services and /rosout
        assert!(info["services"].get(format!("/{node}/get_parameters")).is_some(), "{node}: {info}");
        assert_eq!(info["publishers"]["/rosout"], Value::from(vec!["rcl_interfaces/msg/Log"]), "{node}");
        // ros2 node info: its subscriptions, all of them (docs/graph.md, "Subscriptions")
        let mut subscribed: Vec<&str> =
            info["subscriptions"].as_object().unwrap().keys().map(|k| k.as_str()).collect();
        subscribed.sort_unstable();
        assert_eq!(subscribed, subscriptions_of(node), "ros2 node info /{node}");
    }
    let server = &nodes["action_server"];
    for (service, ty) in
        [("/add_model", "perpetua_msgs/srv/AddModel"), ("/delete_model", "perpetua_msgs/srv/DeleteModel")]
    {
        assert_eq!(
            server["services"][service],
            Value::from(vec![ty]),
            "ros2 node info /action_server: {server}"
        );
    }
    for uav in 0..2 {
        let action = format!("/uav_{uav}/move");
        assert_eq!(
            server["action_servers"][&action],
            Value::from(vec!["perpetua_msgs/action/Move"]),
            "ros2 action list: {server}"
        );
    }
    // ros2 topic list -t: every topic of docs/graph.md with its type, and
    // every topic of the graph with one type
    let topics = &got["topics"];
    for (topic, ty, _, _) in TOPICS {
        let types = topics[topic].as_array().unwrap_or_else(|| panic!("ros2 topic list lacks {topic}"));
        assert_eq!(types, &vec![Value::from(ty)], "ros2 topic list -t: {topic}");
    }
    for (topic, types) in topics.as_object().unwrap() {
        assert_eq!(types.as_array().unwrap().len(), 1, "ros2 topic list -t: {topic} has types {types}");
    }
    // ros2 topic info -v: every endpoint of the four nodes announces its
    // type's RIHS01 hash (in its USER_DATA, as rmw does), rosidl's
    let mut hashed = 0;
    for (topic, ends) in got["endpoints"].as_object().unwrap() {
        let ty = topics[topic][0].as_str().unwrap();
        for pair in ends["type_hashes"].as_array().unwrap() {
            let (node, hash) = (pair[0].as_str().unwrap(), pair[1].as_str().unwrap());
            if NODES.contains(&node) {
                assert_eq!(
                    Some(hash),
                    perpetua_msgs::type_hash(ty),
                    "ros2 topic info -v {topic}: {node}'s type hash"
                );
                hashed += 1;
            }
        }
    }
    assert!(hashed >= 20, "{hashed} endpoints with a type hash");
    // ros2 topic info -v: every endpoint belongs to a named node
    let named: Vec<&str> = NODES.iter().copied().chain(["rclpy_graph"]).collect();
    for (topic, ends) in got["endpoints"].as_object().unwrap() {
        for side in ["publishers", "subscriptions"] {
            for node in ends[side].as_array().unwrap() {
                assert!(
                    named.contains(&node.as_str().unwrap()),
                    "ros2 topic info -v {topic}: {side} of {node}"
                );
            }
        }
    }
}

#[test]
fn ros2_topic_echo_decodes_every_topic_with_its_documented_qos() {
    let domain = domain(1);
    let _launch = start(domain, &["launch", "--duration", "3000", "--lockstep", "--no-record"]);
    let topics: Vec<Value> = TOPICS
        .iter()
        .map(|(name, ty, depth, latched)| {
            serde_json::json!({"name": name, "type": ty, "depth": depth, "transient_local": latched})
        })
        .collect();
    let got = rclpy(domain, "echo", 40, &Value::from(topics).to_string());
    for (topic, ..) in TOPICS {
        assert!(
            got.get(topic).is_some(),
            "ros2 topic echo {topic}: nothing in 40 s; got {:?}",
            got.as_object().unwrap().keys()
        );
    }
    let state = &got["/uav_1"];
    assert_eq!(state["uav_id"], 1);
    assert_eq!(state["time_rewards"].as_array().unwrap().len(), 3);
    assert!(state["state_index"].as_u64().unwrap() < 1080);
    assert_eq!(got["/bubbles"]["bubbles"].as_array().unwrap().len(), 3);
    assert!(
        got["/uav0_reward_collected"]["total"].as_u64().unwrap() >= 1
            || got["/uav1_reward_collected"]["total"].as_u64().unwrap() >= 1
    );
    assert!(!got["/markers"]["markers"].as_array().unwrap().is_empty());
}

/// Physics and action server with one UAV at (-2, 1, 3), more than 1 m
/// from every bubble.
fn one_uav(domain: u16) -> (Process, Process) {
    let physics =
        node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", "real_time_factor:=5.0"]);
    let server = node_process(domain, "action_server", &["-p", "uavs:=1"]);
    (physics, server)
}

#[test]
fn ros2_service_call_add_model_and_delete_model_with_bad_requests() {
    let domain = domain(2);
    let _nodes = one_uav(domain);
    let got = rclpy(domain, "services", 30, "");
    let calls = got["calls"].as_array().unwrap_or_else(|| panic!("{got}"));
    let answer = |i: usize| {
        (
            calls[i]["response"]["success"].as_bool().unwrap(),
            calls[i]["response"]["status_message"].as_str().unwrap().to_owned(),
        )
    };
    assert_eq!(answer(0), (true, "deleted 'bubble_1'".into()));
    assert!(!answer(1).0 && answer(1).1.contains("already popped"), "{:?}", answer(1));
    assert_eq!(answer(2), (true, "added 'bubble_1'".into()));
    for i in [3, 4] {
        assert!(
            !answer(i).0 && answer(i).1.contains("no bubble named 'no_such_bubble'; ")
                || answer(i).1.contains("known: bubble_1, bubble_2, bubble_3"),
            "{:?}",
            answer(i)
        );
    }
    assert!(
        !answer(5).0 && answer(5).1.contains("not the registered place of 'bubble_2'"),
        "{:?}",
        answer(5)
    );
    assert!(!answer(6).0 && answer(6).1.contains("no bubble named ''"), "{:?}", answer(6));
}

/// Two tests share domain 3: one at a time.
static DOMAIN_3: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn ros2_action_send_goal_with_feedback_result_cancel_and_rejection() {
    let _turn = DOMAIN_3.lock().unwrap_or_else(|e| e.into_inner());
    let domain = domain(3);
    let _nodes = one_uav(domain);
    let got = rclpy(domain, "action", 30, "/uav_0/move");
    let done = &got["move"];
    assert_eq!(done["accepted"], true, "{got}");
    assert_eq!(done["status"], 4, "SUCCEEDED: {done}");
    assert_eq!(done["result"]["success"], true);
    assert_eq!(done["result"]["state"]["waypoint"], serde_json::json!({"x": -1.0, "y": 1.0, "z": 3.0}));
    assert!(done["feedback"].as_u64().unwrap() >= 2, "{done}");
    assert!(done["first_feedback"]["distance_left"].as_f64().unwrap() > 0.5);
    let canceled = &got["canceled"];
    assert_eq!(canceled["cancel"]["return_code"], 0, "ERROR_NONE: {canceled}");
    assert_eq!(canceled["status"], 5, "CANCELED: {canceled}");
    assert_eq!(canceled["result"]["success"], false);
    // move_up from z = 3, the top of the grid
    assert_eq!(got["rejected"]["accepted"], false, "{got}");
}

#[test]
fn ros2_param_list_get_set_and_describe() {
    let domain = domain(4);
    let _nodes = one_uav(domain);
    let got = rclpy(domain, "params", 30, "/physics");
    let names: Vec<&str> = got["names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    for n in ["clock_source", "duration_s", "real_time_factor", "starts", "use_sim_time"] {
        assert!(names.contains(&n), "ros2 param list /physics: {names:?}");
    }
    assert_eq!(got["get"][0]["double_value"], 5.0, "ros2 param get: {got}");
    let set = got["set"].as_array().unwrap();
    assert_eq!(set[0]["successful"], true, "ros2 param set real_time_factor 3.0: {set:?}");
    assert_eq!(set[1]["successful"], false);
    assert_eq!(set[1]["reason"], "parameter 'real_time_factor' is -1; allowed: a finite number, at least 0");
    assert_eq!(set[2]["successful"], false);
    assert!(set[2]["reason"].as_str().unwrap().contains("parameter 'duration_s' is read-only"), "{set:?}");
    assert_eq!(got["after"]["double_value"], 3.0);
    let rtf = &got["describe"][0];
    assert_eq!(rtf["name"], "real_time_factor");
    assert_eq!(rtf["read_only"], false);
    assert_eq!(rtf["floating_point_range"][0]["from_value"], 0.0, "ros2 param describe: {rtf}");
    assert_eq!(got["describe"][1]["read_only"], true);
}

#[test]
fn a_use_sim_time_node_follows_the_physics_clock() {
    let domain = domain(5);
    let _nodes = one_uav(domain);
    let got = rclpy(domain, "sim_time", 30, "");
    assert!(got["clocks"].as_u64().unwrap() > 20, "{got}");
    let (now, latest) = (got["now"].as_f64().unwrap(), got["latest_clock"].as_f64().unwrap());
    assert!(now > 0.0 && (now - latest).abs() < 0.5, "the node's time {now} s, the last /clock {latest} s");
}

#[test]
fn the_physics_follows_a_clock_published_by_rclpy() {
    let _turn = DOMAIN_6.lock().unwrap_or_else(|e| e.into_inner());
    let domain = domain(6);
    let _physics =
        node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", "clock_source:=external"]);
    let got = rclpy(domain, "clock_source", 30, "");
    assert_eq!(got["reached"]["1.0"], 1.0, "{got}");
    assert_eq!(got["reached"]["2.5"], 2.5, "{got}");
    assert!(got["max_stamp"].as_f64().unwrap() <= 2.5 + 1e-6, "it does not run ahead of the clock: {got}");
}

#[test]
fn replies_and_samples_of_100_kb_reach_rclpy_and_later_replies_too() {
    let domain = domain(7);
    // Three bubbles with 34,000-character names: /bubbles is a 100 kB sample.
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("long_names.toml");
    let mut toml = String::new();
    for (i, p) in ["[-2.0, 0.0, 2.0]", "[-1.0, 1.0, 2.0]", "[-1.0, 0.0, 3.0]"].iter().enumerate() {
        toml += &format!("[[world.bubbles]]\nname = \"{}{i}\"\nposition = {p}\n", "b".repeat(34_000));
    }
    std::fs::write(&world, toml).unwrap();
    let world_file = format!("world_file:={}", world.display());
    let _physics = node_process(domain, "physics", &["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", &world_file]);
    let _server = node_process(domain, "action_server", &["-p", "uavs:=1", "-p", &world_file]);
    let got = rclpy(domain, "large", 30, "100000");
    assert_eq!(got["bubble_name_lengths"], serde_json::json!([34_001, 34_001, 34_001]), "{got}");
    let replies = got["reply_lengths"].as_array().unwrap();
    // "no bubble named '<name>' in the registry; known: ..." repeats the
    // name and the three long names.
    assert!(replies[0].as_u64().unwrap() > 200_000, "the 100 kB request's reply: {replies:?}");
    assert!(replies[1].as_u64().unwrap() > 100_000, "a later request's reply: {replies:?}");
}

/// The type hashes rosidl wrote in `share/<package>/<kind>/*.json` under
/// `prefix`, by type name.
fn rosidl_hashes(prefix: &std::path::Path, packages: &[&str]) -> std::collections::BTreeMap<String, String> {
    let mut out = std::collections::BTreeMap::new();
    for package in packages {
        for kind in ["msg", "srv", "action"] {
            let Ok(dir) = std::fs::read_dir(prefix.join("share").join(package).join(kind)) else { continue };
            for file in dir.map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "json"))
            {
                let json: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
                for h in json["type_hashes"].as_array().unwrap() {
                    out.insert(
                        h["type_name"].as_str().unwrap().to_owned(),
                        h["hash_string"].as_str().unwrap().to_owned(),
                    );
                }
            }
        }
    }
    out
}

#[test]
fn the_generators_type_hashes_are_those_rosidl_writes() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let msgs = std::env::var("PERPETUA_JAZZY_MSGS")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("target/jazzy/install/perpetua_msgs"));
    let python = std::env::var("PERPETUA_JAZZY_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join(".venv-jazzy/bin/python"));
    let venv = python.parent().unwrap().parent().unwrap().to_path_buf();
    assert!(msgs.exists() && venv.exists(), "run `bash tests/run.sh` (Jazzy and the colcon build of msgs/)");
    // perpetua_msgs by colcon; the standard packages as Jazzy's wheels ship them
    let ours = rosidl_hashes(&msgs, &["perpetua_msgs"]);
    let packages: std::collections::BTreeSet<&str> =
        perpetua_msgs::TYPE_HASHES.iter().map(|(n, _)| n.split('/').next().unwrap()).collect();
    let standard = rosidl_hashes(&venv, &packages.into_iter().collect::<Vec<_>>());
    assert!(ours.len() >= 20, "{ours:?}");
    for (name, hash) in &ours {
        assert_eq!(
            perpetua_msgs::type_hash(name),
            Some(hash.as_str()),
            "{name}: the generator's against rosidl's"
        );
    }
    let mut compared = 0;
    for (name, hash) in perpetua_msgs::TYPE_HASHES {
        if let Some(rosidl) = ours.get(*name).or_else(|| standard.get(*name)) {
            assert_eq!(hash, rosidl, "{name}: the generator's against rosidl's");
            compared += 1;
        }
    }
    // every generated type is one of Jazzy's or ours
    assert_eq!(compared, perpetua_msgs::TYPE_HASHES.len(), "types without a rosidl hash to compare with");
}

/// Two tests share a domain (a test binary has eight): one at a time.
static DOMAIN_6: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn a_users_rclpy_controller_flies_uav_1_beside_uav_controller_0() {
    let _turn = DOMAIN_6.lock().unwrap_or_else(|e| e.into_inner());
    let domain = domain(6);
    // The graph without uav_controller_1: examples/rclpy_controller.py flies UAV 1.
    let _physics = node_process(
        domain,
        "physics",
        &["-p", "starts:=[-2.0, 1.0, 3.0, -2.0, 0.0, 3.0]", "-p", "real_time_factor:=4.0"],
    );
    let _server = node_process(domain, "action_server", &["-p", "uavs:=2"]);
    let _controller_0 = node_process(domain, "uav_controller", &["-p", "uav_id:=0", "-p", "uavs:=2"]);
    let mut node = test_node(domain, "rclpy_controller_watch");
    let rewards = subscribe_all::<perpetua_msgs::perpetua_msgs::msg::RewardCollected>(
        &mut node,
        "/uav1_reward_collected",
    );
    let telemetry =
        subscribe_all::<perpetua_msgs::perpetua_msgs::msg::LearningTelemetry>(&mut node, "/uav_0/telemetry");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = jazzy_python(domain)
        .arg(root.join("examples/rclpy_controller.py"))
        .args(["--uav", "1", "--seconds", "20"])
        .output()
        .expect("the Jazzy venv's python runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: Value = serde_json::from_slice(&out.stdout).unwrap();
    let moves = got["moves"].as_u64().unwrap();
    let learned = got["rewards"].as_u64().unwrap();
    assert!(moves >= 10, "the greedy controller made {moves} moves in 20 s at 4x: {got}");
    assert!(learned >= 2, "it flies to bubbles and pops them: {got}");
    // Conservation: the reward messages of UAV 1 are the rewards its
    // controller got in its results (plus at most the move it left running).
    let mut messages = Vec::new();
    let n = until("the reward messages of UAV 1", 10, || {
        drain(&rewards, &mut messages);
        (messages.len() as u64 >= learned).then_some(messages.len() as u64)
    });
    assert!(n == learned || n == learned + 1, "{n} reward messages, {learned} in the results");
    let mut decisions = Vec::new();
    drain(&telemetry, &mut decisions);
    assert!(decisions.len() >= 10, "uav_controller 0 decided {} times beside it", decisions.len());
}

/// How many fresh clients `a_fresh_rclpy_clients_first_call_is_answered_at_once`
/// runs: 25, or PERPETUA_FIRST_CALL_CLIENTS (BENCHMARKS.md runs 50).
fn first_call_clients() -> usize {
    std::env::var("PERPETUA_FIRST_CALL_CLIENTS").ok().and_then(|n| n.parse().ok()).unwrap_or(25)
}

#[test]
fn a_fresh_rclpy_clients_first_call_is_answered_at_once() {
    // A fresh client's request could reach the action server before the
    // server matched the client's request writer; it was dropped and came
    // again only with Fast DDS's periodic HEARTBEAT, 3 s later (2 of 40
    // clients beside a running episode; patches/rustdds, the preemptive
    // ACKNACK). Each client is a process of its own, as each `ros2 service
    // call` is.
    let _turn = DOMAIN_3.lock().unwrap_or_else(|e| e.into_inner());
    let domain = domain(3);
    let _launch = start(domain, &["launch", "--rtf", "1", "--duration", "300", "--no-record"]);
    let mut seconds: Vec<f64> = (0..first_call_clients())
        .map(|_| {
            let got = rclpy(domain, "first_call", 30, "");
            let s = got["seconds"].as_f64().unwrap_or_else(|| panic!("no first call: {got}"));
            assert!(
                got["response"]["status_message"].as_str().is_some_and(|m| m.contains("no bubble named")),
                "{got}"
            );
            s
        })
        .collect();
    seconds.sort_by(f64::total_cmp);
    let at = |q: f64| seconds[((seconds.len() - 1) as f64 * q).round() as usize];
    eprintln!(
        "first calls of {} fresh rclpy clients: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        seconds.len(),
        at(0.5) * 1e3,
        at(0.99) * 1e3,
        at(1.0) * 1e3
    );
    // The stall was Fast DDS's heartbeat period (3 s); an answer is a
    // round trip on loopback, milliseconds even on a loaded machine.
    assert!(at(1.0) < 1.0, "a first call took {:.3} s: {seconds:?}", at(1.0));
}

/// The four nodes of a two-UAV graph, each its own process, as a user
/// starts them by hand.
fn four_nodes(domain: u16) -> Vec<Process> {
    vec![
        node_process(
            domain,
            "physics",
            &[
                "-p",
                "starts:=[-2.0, 1.0, 3.0, -2.0, 0.0, 3.0]",
                "-p",
                "real_time_factor:=1.0",
                "-p",
                "duration_s:=600.0",
            ],
        ),
        node_process(domain, "action_server", &["-p", "uavs:=2"]),
        node_process(
            domain,
            "uav_controller",
            &["-r", "__node:=uav_controller_0", "-p", "uav_id:=0", "-p", "uavs:=2"],
        ),
        node_process(
            domain,
            "uav_controller",
            &["-r", "__node:=uav_controller_1", "-p", "uav_id:=1", "-p", "uavs:=2"],
        ),
    ]
}

/// A fresh rclpy client's view: every node answers set_parameters, the
/// action server a /delete_model, every topic is heard.
fn assert_everything_answers(domain: u16, after: &str) {
    let nodes = ["physics", "action_server", "uav_controller_0", "uav_controller_1"];
    let topics: Vec<Value> = [
        ("/clock", "rosgraph_msgs/msg/Clock", 10, false),
        ("/uav_0/pose", "geometry_msgs/msg/PoseStamped", 10, false),
        ("/uav_1", "perpetua_msgs/msg/UavState", 1, true),
        ("/bubbles", "perpetua_msgs/msg/Bubbles", 1, true),
        ("/uav_0/telemetry", "perpetua_msgs/msg/LearningTelemetry", 1000, true),
        ("/uav_1/telemetry", "perpetua_msgs/msg/LearningTelemetry", 1000, true),
    ]
    .iter()
    .map(|(n, t, d, l)| serde_json::json!([n, t, d, l]))
    .collect();
    let arg = serde_json::json!({"nodes": nodes, "topics": topics});
    let got = rclpy(domain, "answers", 20, &arg.to_string());
    for node in nodes {
        assert!(got["set_parameters"][node].is_f64(), "after {after}: /{node} set_parameters: {got}");
    }
    assert!(got["delete_model"].is_f64(), "after {after}: /delete_model: {got}");
    for t in &topics {
        let name = t[0].as_str().unwrap();
        assert!(got["heard"][name].is_f64(), "after {after}: {name} not heard: {got}");
    }
    eprintln!("after {after}: {got}");
}

#[test]
fn after_nodes_are_killed_and_restarted_every_service_answers_and_every_topic_is_heard() {
    let _turn = DOMAIN_6.lock().unwrap_or_else(|e| e.into_inner());
    let domain = domain(6);
    let mut nodes = four_nodes(domain);
    assert_everything_answers(domain, "the start");
    for round in 1..=2 {
        // All four killed (as a user's kill -9 of the launcher's nodes) and
        // started again by hand.
        for n in &mut nodes {
            let _ = n.0.kill();
            let _ = n.0.wait();
        }
        nodes = four_nodes(domain);
        assert_everything_answers(domain, &format!("all four killed and restarted, round {round}"));
        // One node, the action server, killed and restarted.
        let _ = nodes[1].0.kill();
        let _ = nodes[1].0.wait();
        nodes[1] = node_process(domain, "action_server", &["-p", "uavs:=2"]);
        assert_everything_answers(domain, &format!("the action server killed and restarted, round {round}"));
    }
}
