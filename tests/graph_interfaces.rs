//! The graph's interfaces from a separate ROS 2 participant, as any ROS 2
//! tool would use them: the bubble services, the move action (goal,
//! rejection, feedback, result, cancel, timeout), the parameter services,
//! and the physics following an external /clock.

mod common;

use std::time::{Duration, Instant};

use common::*;
use perpetua_msgs::geometry_msgs::msg::{Point, PoseStamped};
use perpetua_msgs::perpetua_msgs::action::{Move, Move_Feedback, Move_Goal, Move_Result};
use perpetua_msgs::perpetua_msgs::msg::{Bubbles, UavState};
use perpetua_msgs::perpetua_msgs::srv::{
    AddModel, AddModel_Request, AddModel_Response, DeleteModel, DeleteModel_Request, DeleteModel_Response,
};
use perpetua_msgs::ros2::{action_type_name, message_type_name, service_type_name};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use ros2_client::action::{ActionClient, ActionClientQosPolicies};
use ros2_client::action_msgs::{CancelGoalResponseEnum, GoalStatusEnum};
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParametersRequest, GetParametersResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::service::Client;
use ros2_client::{Message, Node, Parameter, ParameterValue, ServiceMapping, ServiceTypeName};

/// One UAV at (-2, 1, 3), the only way-point more than 1 m from every bubble.
const ONE_UAV: [&str; 4] = ["-p", "uavs:=1", "-p", "service_mapping:=enhanced"];

fn physics(domain: u16, extra: &[&str]) -> Process {
    let mut args = vec!["-p", "starts:=[-2.0, 1.0, 3.0]", "-p", "real_time_factor:=5.0"];
    args.extend_from_slice(extra);
    node_process(domain, "physics", &args)
}

/// Calls a service, resending until answered (a request sent before the
/// reply path has matched is lost). Only for idempotent warm-up calls.
fn call_retrying<Q: Message + Clone + 'static, P: Message + 'static>(client: &Client<Q, P>, request: Q) -> P {
    until("a service response", 30, || {
        client.send_request(request.clone()).unwrap();
        let deadline = Instant::now() + Duration::from_millis(500);
        while Instant::now() < deadline {
            if let Ok(Some((_, response))) = client.receive_response() {
                return Some(response);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    })
}

/// Calls a service once the path is known to work.
fn call<Q: Message + Clone + 'static, P: Message + 'static>(client: &Client<Q, P>, request: Q) -> P {
    let id = client.send_request(request).unwrap();
    until("a service response", 10, || match client.receive_response() {
        Ok(Some((rid, response))) if rid == id => Some(response),
        _ => None,
    })
}

fn client<Q: Message + Clone + 'static, P: Message + 'static>(
    node: &mut Node,
    service: &str,
    type_name: &ServiceTypeName,
) -> Client<Q, P> {
    let qos = volatile(10);
    node.create_client::<Q, P>(ServiceMapping::Enhanced, &name(service), type_name, qos.clone(), qos).unwrap()
}

#[test]
fn any_ros_client_pops_and_restores_bubbles_and_bad_requests_are_refused() {
    let domain = domain(1);
    let _server = node_process(domain, "action_server", &ONE_UAV);
    let _physics = physics(domain, &[]);
    let mut node = test_node(domain, "service_caller");
    let delete: Client<DeleteModel_Request, DeleteModel_Response> =
        client(&mut node, "/delete_model", &service_type_name::<DeleteModel>());
    let add: Client<AddModel_Request, AddModel_Response> =
        client(&mut node, "/add_model", &service_type_name::<AddModel>());
    let bubbles = subscribe_all::<Bubbles>(&mut node, "/bubbles");

    let r = call_retrying(&delete, DeleteModel_Request { name: "bubble_9".into() });
    assert!(!r.success && r.status_message.contains("no bubble named 'bubble_9'"), "{r:?}");
    let _ = call_retrying(&add, AddModel_Request { name: "bubble_9".into(), ..Default::default() });

    let r = call(&delete, DeleteModel_Request { name: "bubble_2".into() });
    assert!(r.success, "{r:?}");
    let r = call(&delete, DeleteModel_Request { name: "bubble_2".into() });
    assert!(!r.success && r.status_message.contains("already popped"), "{r:?}");
    let wrong = Point { x: 0.0, y: 0.0, z: 0.0 };
    let r = call(&add, AddModel_Request { name: "bubble_2".into(), has_position: true, position: wrong });
    assert!(!r.success && r.status_message.contains("not the registered place"), "{r:?}");
    let nan = Point { x: f64::NAN, y: 1.0, z: 2.0 };
    let r = call(&add, AddModel_Request { name: "bubble_2".into(), has_position: true, position: nan });
    assert!(!r.success && r.status_message.contains("not finite"), "{r:?}");
    // The world stayed as it was: bubble_2 is still popped.
    let popped = until("bubble_2 popped on /bubbles", 10, || {
        let mut all = Vec::new();
        drain(&bubbles, &mut all);
        all.into_iter().rev().find(|b| b.bubbles.iter().any(|x| x.name == "bubble_2" && !x.available))
    });
    assert!(popped.bubbles.iter().filter(|x| x.name != "bubble_2").all(|x| x.available));
    let right = Point { x: -1.0, y: 1.0, z: 2.0 };
    let r = call(&add, AddModel_Request { name: "bubble_2".into(), has_position: true, position: right });
    assert!(r.success, "{r:?}");
    let r = call(
        &add,
        AddModel_Request { name: "bubble_2".into(), has_position: false, position: Point::default() },
    );
    assert!(!r.success && r.status_message.contains("already in the world"), "{r:?}");
    until("bubble_2 back on /bubbles", 10, || {
        let mut all = Vec::new();
        drain(&bubbles, &mut all);
        all.into_iter().find(|b| b.bubbles.iter().all(|x| x.available))
    });
}

type MoveClient = ActionClient<Move_Goal, Move_Result, Move_Feedback>;

fn move_client(node: &mut Node) -> MoveClient {
    let qos = volatile(10);
    node.create_action_client(
        ServiceMapping::Enhanced,
        &name("/uav_0/move"),
        &action_type_name::<Move>(),
        ActionClientQosPolicies {
            goal_service: qos.clone(),
            result_service: qos.clone(),
            cancel_service: qos.clone(),
            feedback_subscription: volatile(10),
            status_subscription: keep_all(),
        },
    )
    .unwrap()
}

/// Sends a goal; `Some(goal id)` if accepted, `None` if rejected.
fn send(client: &MoveClient, goal: Move_Goal) -> Option<ros2_client::action::GoalId> {
    let (req, id) = client.send_goal(goal).unwrap();
    let response = until("a goal response", 10, || client.receive_goal_response(req).unwrap());
    response.accepted.then_some(id)
}

fn result(client: &MoveClient, id: ros2_client::action::GoalId, secs: u64) -> (GoalStatusEnum, Move_Result) {
    let req = client.request_result(id).unwrap();
    until("a move result", secs, || client.receive_result(req).unwrap())
}

fn step(m: &str) -> Move_Goal {
    Move_Goal { r#move: m.into(), ..Default::default() }
}

/// Waits until the action server publishes UAV 0's state (it is up and
/// has a pose), and until the client's services and feedback have matched
/// the server's endpoints (as a ROS 2 client's `wait_for_server`).
fn wait_for_server(node: &mut Node, client: &MoveClient) {
    let states = subscribe_all::<UavState>(node, "/uav_0");
    until("UAV 0's state", 30, || states.take().ok().flatten());
    let node = &*node;
    // One after the other: each wait ends at once if its match came already.
    let matched = async {
        client.goal_client().wait_for_service(node).await;
        client.result_client().wait_for_service(node).await;
        client.cancel_client().wait_for_service(node).await;
        client.feedback_subscription().wait_for_publisher(node).await;
    };
    let timeout = async {
        smol::Timer::after(Duration::from_secs(30)).await;
        panic!("the move action's endpoints did not match in 30 s");
    };
    smol::block_on(smol::future::or(matched, timeout));
}

#[test]
fn a_move_goal_from_a_test_client_moves_the_uav_and_returns_the_state_reached() {
    let domain = domain(2);
    let _server = node_process(domain, "action_server", &ONE_UAV);
    let _physics = physics(domain, &[]);
    let mut node = test_node(domain, "move_caller");
    let client = move_client(&mut node);
    wait_for_server(&mut node, &client);

    let rosout = subscribe_all::<perpetua_msgs::rcl_interfaces::msg::Log>(&mut node, "/rosout");
    // Off the grid: x = -3 does not exist. The protocol has no field for
    // the reason: the action server logs it to /rosout.
    assert_eq!(send(&client, step("move_left")), None);
    let log = until("the reason on /rosout", 10, || {
        let mut all = Vec::new();
        drain(&rosout, &mut all);
        all.into_iter().find(|l| l.msg.contains("rejected a move goal for UAV 0"))
    });
    assert!(
        log.msg.contains("move_left from way-point") && log.msg.contains("would leave the grid"),
        "{log:?}"
    );
    assert_eq!(log.name, "action_server");
    assert_eq!(send(&client, step("move_sideways")), None);
    // A way-point target: (-2, 0, 3).
    let goal = Move_Goal { r#move: String::new(), target: Point { x: -2.0, y: 0.0, z: 3.0 } };
    let id = send(&client, goal).expect("accepted");
    // Already moving: a second goal is refused.
    assert_eq!(send(&client, step("move_down")), None);
    let feedback = until("feedback", 20, || client.receive_feedback(id).ok().flatten());
    assert!(feedback.distance_left > 0.0 && feedback.distance_left < 1.2, "{feedback:?}");
    let (status, r) = result(&client, id, 30);
    assert_eq!(status, GoalStatusEnum::Succeeded);
    assert!(r.success, "{r:?}");
    assert_eq!((r.state.waypoint.x, r.state.waypoint.y, r.state.waypoint.z), (-2.0, 0.0, 3.0));
    assert_eq!(r.state.time_rewards.len(), 3);

    // A cancel that names another goal cancels nothing; one that names
    // the goal stops the move: back towards (-2, 1, 3), canceled at once.
    let id = send(&client, step("move_forward")).expect("accepted");
    let cancel = client.cancel_goal(ros2_client::action::GoalId::new_random()).unwrap();
    let response = until("the cancel response", 10, || client.receive_cancel_response(cancel).unwrap());
    assert_eq!(response.return_code, CancelGoalResponseEnum::UnknownGoal);
    assert!(response.goals_canceling.is_empty());
    let cancel = client.cancel_goal(id).unwrap();
    let response = until("the cancel response", 10, || client.receive_cancel_response(cancel).unwrap());
    assert_eq!(response.return_code, CancelGoalResponseEnum::None);
    assert_eq!(response.goals_canceling.iter().map(|g| g.goal_id).collect::<Vec<_>>(), [id]);
    let (status, r) = result(&client, id, 10);
    assert_eq!(status, GoalStatusEnum::Canceled);
    assert!(!r.success && r.message.contains("canceled"), "{r:?}");
    // The goal has ended: canceling it again says so.
    let cancel = client.cancel_goal(id).unwrap();
    let response = until("the cancel response", 10, || client.receive_cancel_response(cancel).unwrap());
    assert_eq!(response.return_code, CancelGoalResponseEnum::GoalTerminated);
}

#[test]
fn a_move_that_cannot_finish_is_aborted_after_the_timeout() {
    let domain = domain(3);
    // The physics cannot fly faster than 1 cm/s: no move completes in 10 s.
    let _server = node_process(domain, "action_server", &ONE_UAV);
    let _physics = physics(domain, &["-p", "set:=['physics.v_max=0.01']", "-p", "real_time_factor:=20.0"]);
    let mut node = test_node(domain, "timeout_caller");
    let client = move_client(&mut node);
    wait_for_server(&mut node, &client);
    let id = send(&client, step("move_backward")).expect("accepted");
    let (status, r) = result(&client, id, 30);
    assert_eq!(status, GoalStatusEnum::Aborted);
    assert!(!r.success && r.message.contains("timed out after 10 s"), "{r:?}");
}

#[test]
fn parameters_are_read_and_set_remotely_and_ill_typed_ones_refused() {
    let domain = domain(4);
    let _physics = physics(domain, &["-r", "__node:=sim"]);
    let mut node = test_node(domain, "param_caller");
    let get: Client<GetParametersRequest, GetParametersResponse> =
        client(&mut node, "/sim/get_parameters", &ServiceTypeName::new("rcl_interfaces", "GetParameters"));
    let set: Client<SetParametersRequest, SetParametersResponse> =
        client(&mut node, "/sim/set_parameters", &ServiceTypeName::new("rcl_interfaces", "SetParameters"));
    let value = |get: &Client<_, _>| -> ParameterValue {
        let r: GetParametersResponse =
            call_retrying(get, GetParametersRequest { names: vec!["real_time_factor".into()] });
        ParameterValue::from(r.values[0].clone())
    };
    assert_eq!(value(&get), ParameterValue::Double(5.0), "given with -p at start");
    let set_one = |name: &str, value: ParameterValue| {
        let r: SetParametersResponse = call_retrying(
            &set,
            SetParametersRequest { parameter: vec![Parameter { name: name.into(), value }.into()] },
        );
        (r.results[0].successful, r.results[0].reason.clone())
    };
    assert!(set_one("real_time_factor", ParameterValue::Double(2.0)).0);
    assert_eq!(value(&get), ParameterValue::Double(2.0));
    let (ok, reason) = set_one("real_time_factor", ParameterValue::String("fast".into()));
    // Refused with a reason that names the parameter and its type.
    assert!(
        !ok && reason.contains("real_time_factor") && reason.to_lowercase().contains("double"),
        "{reason}"
    );
    let (ok, _) = set_one("warp_speed", ParameterValue::Double(9.0));
    assert!(!ok);
    // A run-time set is checked as the start value is, and a parameter read
    // only at start is refused; each with a reason naming it.
    for (name, v, says) in [
        ("real_time_factor", ParameterValue::Double(-1.0), "allowed: a finite number, at least 0"),
        ("real_time_factor", ParameterValue::Double(f64::NAN), "allowed: a finite number, at least 0"),
        ("real_time_factor", ParameterValue::Double(f64::INFINITY), "allowed: a finite number, at least 0"),
        ("duration_s", ParameterValue::Double(5.0), "parameter 'duration_s' is read-only"),
        ("clock_source", ParameterValue::String("external".into()), "parameter 'clock_source' is read-only"),
    ] {
        let (ok, reason) = set_one(name, v.clone());
        assert!(!ok && reason.contains(name) && reason.contains(says), "{name} = {v:?}: {reason}");
    }
    assert_eq!(value(&get), ParameterValue::Double(2.0));

    // Descriptors, as `ros2 param describe` shows them.
    let describe: Client<DescribeParametersRequest, DescribeParametersResponse> = client(
        &mut node,
        "/sim/describe_parameters",
        &ServiceTypeName::new("rcl_interfaces", "DescribeParameters"),
    );
    let names = ["real_time_factor", "duration_s", "clock_source"];
    let r: DescribeParametersResponse = call_retrying(
        &describe,
        DescribeParametersRequest { names: names.iter().map(|n| (*n).into()).collect() },
    );
    let [rtf, duration, clock] = [0, 1, 2].map(|i| &r.values[i]);
    assert_eq!((rtf.name.as_str(), rtf.read_only), ("real_time_factor", false), "{rtf:?}");
    assert!(rtf.description.contains("simulated seconds per wall second"), "{rtf:?}");
    assert_eq!(rtf.floating_point_range.len(), 1, "{rtf:?}");
    assert_eq!(rtf.floating_point_range[0].from_value, 0.0);
    assert!(
        duration.read_only && duration.additional_constraints.contains("read at start only"),
        "{duration:?}"
    );
    assert!(
        clock.read_only && clock.additional_constraints.contains("one of internal, external"),
        "{clock:?}"
    );
}

#[test]
fn the_physics_follows_an_external_clock_in_a_namespace_with_a_remap() {
    let domain = domain(0);
    // In namespace /team its relative names move (/team/clock), and one is
    // remapped: uav_0/pose -> /observed/pose.
    let _physics = physics(
        domain,
        &["-p", "clock_source:=external", "-r", "__ns:=/team", "-r", "uav_0/pose:=/observed/pose"],
    );
    let mut node = test_node(domain, "clock_source");
    let t = node.create_topic(&name("/team/clock"), message_type_name::<Clock>(), &volatile(10)).unwrap();
    let clock = node.create_publisher::<Clock>(&t, None).unwrap();
    let t = node
        .create_topic(&name("/observed/pose"), message_type_name::<PoseStamped>(), &volatile(10))
        .unwrap();
    let poses = node.create_subscription::<PoseStamped>(&t, Some(volatile(1000))).unwrap();
    let stamp = |p: &PoseStamped| f64::from(p.header.stamp.sec) + f64::from(p.header.stamp.nanosec) * 1e-9;
    for target in [1.0, 2.5] {
        let latest = until(&format!("a pose stamped {target} s"), 30, || {
            clock
                .publish(Clock {
                    clock: perpetua_msgs::builtin_interfaces::msg::Time {
                        sec: target as i32,
                        nanosec: ((target % 1.0) * 1e9) as u32,
                    },
                })
                .unwrap();
            std::thread::sleep(Duration::from_millis(50));
            let mut all = Vec::new();
            drain(&poses, &mut all);
            all.iter()
                .map(stamp)
                .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))))
                .filter(|&s| (s - target).abs() < 1e-6)
        });
        assert!((latest - target).abs() < 1e-6);
        // It does not run ahead of the clock.
        std::thread::sleep(Duration::from_millis(300));
        let mut all = Vec::new();
        drain(&poses, &mut all);
        assert!(all.iter().all(|p| stamp(p) <= target + 1e-6));
    }
}

#[test]
fn malformed_samples_are_dropped_and_the_nodes_keep_running() {
    let domain = domain(5);
    let _server = node_process(domain, "action_server", &ONE_UAV);
    let _physics = physics(domain, &[]);
    let mut node = test_node(domain, "vandal");
    // A Clock's 8 bytes on the pose topic: too short for a PoseStamped.
    let t =
        node.create_topic(&name("/uav_0/pose"), message_type_name::<PoseStamped>(), &volatile(10)).unwrap();
    let garbage = node.create_publisher::<Clock>(&t, None).unwrap();
    // A setpoint that is not finite.
    let t = node
        .create_topic(
            &name("/uav_0/setpoint"),
            message_type_name::<perpetua_msgs::geometry_msgs::msg::PointStamped>(),
            &keep_all(),
        )
        .unwrap();
    let setpoint =
        node.create_publisher::<perpetua_msgs::geometry_msgs::msg::PointStamped>(&t, None).unwrap();
    let delete: Client<DeleteModel_Request, DeleteModel_Response> =
        client(&mut node, "/delete_model", &service_type_name::<DeleteModel>());
    let _ = call_retrying(&delete, DeleteModel_Request { name: "warm_up".into() });
    for _ in 0..20 {
        garbage.publish(Clock::default()).unwrap();
        let nan = Point { x: f64::NAN, y: 0.0, z: 0.0 };
        setpoint
            .publish(perpetua_msgs::geometry_msgs::msg::PointStamped { point: nan, ..Default::default() })
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    // Both nodes still answer and the UAV is still where it was.
    let r = call(&delete, DeleteModel_Request { name: "bubble_1".into() });
    assert!(r.success, "{r:?}");
    let states = subscribe_all::<UavState>(&mut node, "/uav_0");
    let (s, _) = until("a fresh state", 10, || states.take().ok().flatten());
    assert!((s.position.x + 2.0).abs() < 0.1 && (s.position.z - 3.0).abs() < 0.1, "{s:?}");
}
