//! The `action_server` node: the laws of the environment
//! (perpetua-world's `ActionServer`) over DDS. It applies the laws at each
//! tick of the UAVs' poses, credits rewards (`uavN_reward_collected`),
//! publishes each UAV's state (`uav_N`), the bubbles and the markers,
//! serves `add_model`/`delete_model`, and executes each UAV's moves as the
//! `uav_N/move` action, sending the setpoints.

use std::collections::HashMap;
use std::time::Duration;

use anyhow::{anyhow, bail};
use futures::StreamExt as _;
use perpetua_graph::messages;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, PoseStamped};
use perpetua_msgs::perpetua_msgs::action::{Move, Move_Feedback, Move_Goal, Move_Result};
use perpetua_msgs::perpetua_msgs::msg::{Bubbles, RewardCollected, UavState as UavStateMsg};
use perpetua_msgs::perpetua_msgs::srv::{
    AddModel, AddModel_Request, AddModel_Response, DeleteModel, DeleteModel_Request, DeleteModel_Response,
};
use perpetua_msgs::ros2::{action_type_name, service_type_name};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_msgs::visualization_msgs::msg::MarkerArray;
use perpetua_world::{
    ActionServerProtocol, CancelCode, CancelTarget, GoalRecord, GoalStatus, ResultAnswer, ServerOptions,
    ServerOutput,
};
use ros2_client::action::{ActionServerQosPolicies, GetResultResponse, SendGoalResponse};
use ros2_client::action_msgs::{GoalInfo, GoalStatus as GoalStatusMsg, GoalStatusArray, GoalStatusEnum};
use ros2_client::log::LogLevel;
use ros2_client::{ParameterValue as P, RmwRequestId};

use crate::checkpoint::Checkpoint;
use crate::graph::{
    goal_id, header, latched_qos, point, point3, reward_topic, ros_goal_id, seconds, state_message,
    state_topic, stream_qos, time, uav_topic, EVENT_DEPTH,
};
use crate::hop_trace::{self, Step};
use crate::runtime::{self, Allowed, ParamSpec, RosNode};
use crate::{config_params, load_config, service_mapping, MAX_UAVS, SERVICE_MAPPINGS};

/// The parameters of the action server.
pub fn params() -> Vec<ParamSpec> {
    let mut p = config_params();
    p.extend([
        ParamSpec::new("uavs", P::Integer(2), "number of UAVs").allowed(Allowed::Integers(1, MAX_UAVS)),
        ParamSpec::new(
            "service_mapping",
            P::String("enhanced".into()),
            "enhanced (Fast DDS, Jazzy's default) or cyclone",
        )
        .allowed(Allowed::Words(SERVICE_MAPPINGS)),
        ParamSpec::new(
            "state_period_s",
            P::Double(perpetua_graph::messages::STATE_PERIOD_S),
            "publish each UAV's state at least this often, simulated s; 0: at every tick",
        )
        .allowed(Allowed::AtLeast(0.0)),
        ParamSpec::new(
            "lockstep",
            P::Boolean(false),
            "acknowledge each tick on tick_ack once the laws ran and every UAV whose move ended has its next goal",
        ),
        crate::checkpoint::param(),
    ]);
    p
}

type MoveServer = ros2_client::action::ActionServer<Move_Goal, Move_Result, Move_Feedback>;

fn status_enum(s: GoalStatus) -> GoalStatusEnum {
    match s {
        GoalStatus::Unknown => GoalStatusEnum::Unknown,
        GoalStatus::Accepted => GoalStatusEnum::Accepted,
        GoalStatus::Executing => GoalStatusEnum::Executing,
        GoalStatus::Canceling => GoalStatusEnum::Canceling,
        GoalStatus::Succeeded => GoalStatusEnum::Succeeded,
        GoalStatus::Canceled => GoalStatusEnum::Canceled,
        GoalStatus::Aborted => GoalStatusEnum::Aborted,
    }
}

fn stamp(ns: i64) -> ros2_client::builtin_interfaces::Time {
    ros2_client::builtin_interfaces::Time::from_nanos(ns)
}

/// The result message of an ended goal.
fn result_message(protocol: &ActionServerProtocol, uav: usize, g: &GoalRecord) -> Move_Result {
    let Some(r) = &g.result else { return Move_Result::default() };
    let grid = &protocol.core().world().config().grid;
    let index = protocol.space().index(&r.result.state);
    Move_Result {
        success: r.result.success(),
        message: r.result.message(),
        reward: r.result.reward,
        state: state_message(grid, uav, r.t, &r.position, &r.result.state, index, None),
    }
}

/// The action server's endpoints.
struct Endpoints {
    setpoints: Vec<ros2_client::Publisher<PointStamped>>,
    states: Vec<ros2_client::Publisher<UavStateMsg>>,
    rewards: Vec<ros2_client::Publisher<RewardCollected>>,
    moves: Vec<MoveServer>,
    ack: ros2_client::Publisher<Clock>,
    bubbles: ros2_client::Publisher<Bubbles>,
    markers: ros2_client::Publisher<MarkerArray>,
}

/// Logs a failed publish or reply: the node goes on.
fn logged<E: std::fmt::Debug>(ros: &RosNode, what: &str, r: Result<(), E>) {
    if let Err(e) = r {
        ros.log(LogLevel::Warn, &format!("{what} failed: {e:?}"));
    }
}

/// Publishes, sends and logs what the protocol put out.
fn publish_outputs(
    ros: &RosNode,
    protocol: &mut ActionServerProtocol,
    out: &Endpoints,
    waiting_results: &mut HashMap<(usize, perpetua_world::GoalId), Vec<RmwRequestId>>,
) {
    while let Some(o) = protocol.poll_output() {
        let now = protocol.now();
        match o {
            ServerOutput::Setpoint { uav, position } => {
                hop_trace::stamp(Step::SetpointOut, uav, now);
                logged(
                    ros,
                    "publishing a setpoint",
                    out.setpoints[uav].publish(PointStamped { header: header(now), point: point(&position) }),
                )
            }
            ServerOutput::State { uav } => logged(
                ros,
                "publishing a state",
                out.states[uav].publish(messages::published_state_message(protocol, uav)),
            ),
            ServerOutput::Reward { pop, total, t } => logged(
                ros,
                "publishing a reward",
                out.rewards[pop.uav].publish(messages::reward_message(protocol, &pop, total, t)),
            ),
            ServerOutput::Bubbles => logged(
                ros,
                "publishing the bubbles",
                out.bubbles.publish(messages::bubbles(protocol.core().world(), now)),
            ),
            ServerOutput::Markers => logged(
                ros,
                "publishing the markers",
                out.markers.publish(messages::markers(protocol.core().world(), protocol.positions(), now)),
            ),
            ServerOutput::Feedback { uav, goal } => {
                if let Some((p, left)) = protocol.core().feedback(uav, protocol.positions()) {
                    let feedback = Move_Feedback { position: point(&p), distance_left: left };
                    logged(
                        ros,
                        "sending feedback",
                        out.moves[uav].send_feedback(ros_goal_id(goal), feedback),
                    );
                }
            }
            ServerOutput::GoalEnded { uav, goal } => {
                let Some(g) = protocol.goal(uav, goal) else { continue };
                let (status, result) = (status_enum(g.status), result_message(protocol, uav, g));
                hop_trace::stamp(Step::ResultOut, uav, now);
                for req in waiting_results.remove(&(uav, goal)).unwrap_or_default() {
                    let response = GetResultResponse { status, result: result.clone() };
                    logged(ros, "sending a move result", out.moves[uav].send_result(req, response));
                }
            }
            ServerOutput::Statuses { uav } => {
                let list = protocol
                    .goal_statuses(uav)
                    .map(|g| GoalStatusMsg {
                        goal_info: GoalInfo { goal_id: ros_goal_id(g.id), stamp: stamp(g.accepted_ns) },
                        status: status_enum(g.status),
                    })
                    .collect();
                logged(
                    ros,
                    "publishing goal statuses",
                    out.moves[uav].send_goal_statuses(GoalStatusArray { status_list: list }),
                );
            }
            ServerOutput::TickAck { t } => {
                logged(ros, "acknowledging a tick", out.ack.publish(Clock { clock: time(t) }))
            }
            ServerOutput::Log { severity, message } => ros.log_severity(severity, &message),
        }
    }
}

/// Runs the action server until it is stopped.
pub fn run(args: Vec<String>) -> anyhow::Result<()> {
    let mut ros = RosNode::start("action_server", &params(), args)?;
    let config = load_config(&ros)?;
    let n = usize::try_from(ros.i64("uavs"))
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| anyhow!("parameter 'uavs' must be at least 1"))?;
    let mapping = service_mapping(&ros.string("service_mapping"))?;
    let grid = config.world.grid.clone();
    let options = ServerOptions {
        state_period_s: ros.f64("state_period_s"),
        lockstep: matches!(ros.param("lockstep"), P::Boolean(true)),
        // Its subscribers join late and can lose a sample.
        republish: true,
    };
    let mut protocol = ActionServerProtocol::new(&config.world, config.move_params(), n, options);
    let mut checkpoint = match Checkpoint::open::<ActionServerProtocol>(&ros, "action_server")? {
        None => None,
        Some((checkpoint, None)) => Some(checkpoint),
        Some((checkpoint, Some(saved))) => {
            if saved.uav_count() != n {
                bail!("checkpoint {} holds {} UAVs, not {n}", checkpoint.path().display(), saved.uav_count());
            }
            let pops = saved.core().pops().to_vec();
            ros.log(
                LogLevel::Info,
                &format!(
                    "resuming the episode from checkpoint {} at t = {:.2} s: pops {pops:?}, {} bubbles available",
                    checkpoint.path().display(),
                    saved.now().max(0.0),
                    saved.core().world().bubbles().iter().filter(|b| b.available).count()
                ),
            );
            protocol = saved;
            protocol.resume();
            Some(checkpoint)
        }
    };

    let mut pose_subs = Vec::new();
    let service_qos = stream_qos(10);
    let mut out = Endpoints {
        setpoints: Vec::new(),
        states: Vec::new(),
        rewards: Vec::new(),
        moves: Vec::new(),
        ack: ros.publisher::<Clock>("tick_ack", &stream_qos(10))?,
        bubbles: ros.publisher::<Bubbles>("bubbles", &latched_qos(1))?,
        markers: ros.publisher::<MarkerArray>("markers", &latched_qos(1))?,
    };
    for uav in 0..n {
        pose_subs.push(ros.subscription::<PoseStamped>(&uav_topic(uav, "pose"), &stream_qos(10))?);
        out.setpoints.push(ros.publisher::<PointStamped>(&uav_topic(uav, "setpoint"), &latched_qos(1))?);
        out.states.push(ros.publisher::<UavStateMsg>(&state_topic(uav), &latched_qos(1))?);
        out.rewards.push(ros.publisher::<RewardCollected>(&reward_topic(uav), &latched_qos(EVENT_DEPTH))?);
        let qos = ActionServerQosPolicies {
            goal_service: service_qos.clone(),
            result_service: service_qos.clone(),
            cancel_service: service_qos.clone(),
            feedback_publisher: stream_qos(1),
            status_publisher: latched_qos(1),
        };
        let name = ros.names.name(&uav_topic(uav, "move"))?;
        out.moves.push(ros.node.create_action_server::<Move_Goal, Move_Result, Move_Feedback>(
            mapping,
            &name,
            &action_type_name::<Move>(),
            qos,
        )?);
    }
    let name = ros.names.name("add_model")?;
    let add_server = ros.node.create_server::<AddModel_Request, AddModel_Response>(
        mapping,
        &name,
        &service_type_name::<AddModel>(),
        service_qos.clone(),
        service_qos.clone(),
    )?;
    let name = ros.names.name("delete_model")?;
    let delete_server = ros.node.create_server::<DeleteModel_Request, DeleteModel_Response>(
        mapping,
        &name,
        &service_type_name::<DeleteModel>(),
        service_qos.clone(),
        service_qos,
    )?;
    ros.log(
        LogLevel::Info,
        &format!(
            "{n} UAVs, {} bubbles, r = {} m",
            config.world.bubbles.len(),
            config.world.acceptance_radius
        ),
    );

    let mut stop = ros.stop_requests();
    let ros = &ros;
    runtime::block_on(async move {
        let mut waiting_results: HashMap<(usize, perpetua_world::GoalId), Vec<RmwRequestId>> = HashMap::new();
        let mut poses = runtime::indexed_samples(&pose_subs);
        let servers: Vec<_> = out.moves.iter().map(|m| m.servers()).collect();
        let mut goals = runtime::indexed(servers.iter().map(|s| s.0.receive_request_stream()));
        let mut cancels = runtime::indexed(servers.iter().map(|s| s.1.receive_request_stream()));
        let mut results = runtime::indexed(servers.iter().map(|s| s.2.receive_request_stream()));
        let mut deletes = delete_server.receive_request_stream();
        let mut adds = add_server.receive_request_stream();
        // Lockstep waits for the next goals as long as it takes; every 5 s
        // of waiting for the same goal it says so.
        let mut waiting_report = tokio::time::interval(Duration::from_secs(5));
        waiting_report.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut waited_for = None;
        let mut silence_report = tokio::time::interval(Duration::from_secs(1));
        silence_report.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last_pose = tokio::time::Instant::now();
        let mut said_no_poses = false;
        loop {
            tokio::select! {
                stop = &mut stop => return stop.end(ros),
                Some((uav, sample)) = poses.next() => {
                    last_pose = tokio::time::Instant::now();
                    if std::mem::take(&mut said_no_poses) {
                        ros.log(LogLevel::Info, "poses from the physics again");
                    }
                    ros.accept_sample(sample, format_args!("pose of UAV {uav}"), |pose| {
                        hop_trace::stamp(Step::PoseIn, uav, seconds(&pose.header.stamp));
                        protocol.handle_pose(uav, seconds(&pose.header.stamp), point3(&pose.pose.position))
                    });
                }
                Some((uav, request)) = goals.next() => match request {
                    Ok((req_id, request)) => {
                        let goal = perpetua_world::protocol::move_goal(
                            &grid,
                            &request.goal.r#move,
                            point3(&request.goal.target),
                        );
                        hop_trace::stamp(Step::GoalIn, uav, protocol.now());
                        let verdict = protocol.handle_goal(uav, goal_id(request.goal_id), goal);
                        // Kept before it is answered: a server restarted
                        // after the answer knows the goal it accepted.
                        if let Some(c) = &mut checkpoint {
                            c.write(ros, protocol.revision(), &protocol);
                        }
                        let response =
                            SendGoalResponse { accepted: verdict.accepted, stamp: stamp(verdict.stamp_ns) };
                        logged(ros, "answering a move goal", out.moves[uav].send_goal_response(req_id, response));
                    }
                    Err(e) => ros.log_dropped(format_args!("move goal for UAV {uav}"), format_args!("{e:?}")),
                },
                Some((uav, request)) = results.next() => match request {
                    Ok((req_id, request)) => {
                        let id = goal_id(request.goal_id);
                        let response = match protocol.handle_result_request(uav, id) {
                            ResultAnswer::Pending => {
                                waiting_results.entry((uav, id)).or_default().push(req_id);
                                continue;
                            }
                            ResultAnswer::Ended(g) => GetResultResponse {
                                status: status_enum(g.status),
                                result: result_message(&protocol, uav, g),
                            },
                            ResultAnswer::Unknown => GetResultResponse {
                                status: GoalStatusEnum::Unknown,
                                result: Move_Result::default(),
                            },
                        };
                        logged(ros, "sending a move result", out.moves[uav].send_result(req_id, response));
                    }
                    Err(e) => ros.log_dropped(format_args!("result request for UAV {uav}"), format_args!("{e:?}")),
                },
                Some((uav, request)) = cancels.next() => match request {
                    Ok((req_id, request)) => {
                        let Some(target) = cancel_request_goal(&request) else {
                            ros.log(LogLevel::Warn, &format!("dropped a cancel request for UAV {uav}: not decodable"));
                            continue;
                        };
                        let response = cancel_response(protocol.handle_cancel(uav, target));
                        logged(ros, "answering a cancel request", out.moves[uav].send_cancel_response(req_id, response));
                    }
                    Err(e) => ros.log_dropped(format_args!("cancel request for UAV {uav}"), format_args!("{e:?}")),
                },
                Some(request) = deletes.next() => match request {
                    Ok((req_id, request)) => {
                        let response = match protocol.handle_delete_model(&request.name) {
                            Ok(status_message) => DeleteModel_Response { success: true, status_message },
                            Err(status_message) => DeleteModel_Response { success: false, status_message },
                        };
                        logged(ros, "answering /delete_model", delete_server.send_response(req_id, response));
                    }
                    Err(e) => ros.log_dropped("/delete_model request", format_args!("{e:?}")),
                },
                Some(request) = adds.next() => match request {
                    Ok((req_id, request)) => {
                        let position = request
                            .has_position
                            .then_some([request.position.x, request.position.y, request.position.z]);
                        let response = match protocol.handle_add_model(&request.name, position) {
                            Ok(status_message) => AddModel_Response { success: true, status_message },
                            Err(status_message) => AddModel_Response { success: false, status_message },
                        };
                        logged(ros, "answering /add_model", add_server.send_response(req_id, response));
                    }
                    Err(e) => ros.log_dropped("/add_model request", format_args!("{e:?}")),
                },
                // The physics gone (or paused) while no goal is awaited: said
                // once, and the server waits; it publishes nothing meanwhile.
                _ = silence_report.tick(), if !said_no_poses && protocol.now() >= 0.0 && protocol.waiting_for_goals().is_none() => {
                    if last_pose.elapsed() >= Duration::from_secs(2) {
                        said_no_poses = true;
                        ros.log(
                            LogLevel::Warn,
                            &format!(
                                "no pose from the physics for {:.0} s of wall time; waiting for it",
                                last_pose.elapsed().as_secs_f64()
                            ),
                        );
                    }
                }
                _ = waiting_report.tick(), if protocol.waiting_for_goals().is_some() => {
                    let w = protocol.waiting_for_goals();
                    if let Some((t, uav)) = w.filter(|_| w == waited_for) {
                        // Tick 0 waits for every UAV's first goal in any
                        // pacing; a later tick only in lockstep.
                        let message = if t == 0.0 {
                            format!("waiting for UAV {uav}'s first goal, from its controller")
                        } else {
                            format!("lockstep: waiting for UAV {uav}'s next goal at t = {t:.2} s, from its controller")
                        };
                        ros.log(LogLevel::Warn, &message);
                    }
                    waited_for = w;
                }
            }
            // Before what it changed goes out: the pops published, the
            // results sent and the ticks acknowledged are all in it.
            if let Some(c) = &mut checkpoint {
                c.write(ros, protocol.revision(), &protocol);
            }
            publish_outputs(ros, &mut protocol, &out, &mut waiting_results);
        }
    })?
}

/// A cancel answer as the action protocol's response.
fn cancel_response(answer: perpetua_world::CancelAnswer) -> ros2_client::action_msgs::CancelGoalResponse {
    use ros2_client::action_msgs::{CancelGoalResponse, CancelGoalResponseEnum as Code};
    CancelGoalResponse {
        return_code: match answer.code {
            CancelCode::None => Code::None,
            CancelCode::Rejected => Code::Rejected,
            CancelCode::UnknownGoal => Code::UnknownGoal,
            CancelCode::GoalTerminated => Code::GoalTerminated,
        },
        goals_canceling: answer
            .canceling
            .iter()
            .map(|&(id, ns)| GoalInfo { goal_id: ros_goal_id(id), stamp: stamp(ns) })
            .collect(),
    }
}

/// The goal info of a cancel request. ros2-client keeps the request's
/// field private, but the request is a `GoalInfo` on the wire: encode it
/// and read it back as perpetua-msgs' `action_msgs/msg/GoalInfo`.
fn cancel_request_goal(request: &ros2_client::action_msgs::CancelGoalRequest) -> Option<CancelTarget> {
    let bytes = perpetua_msgs::to_cdr(request).ok()?;
    let info: perpetua_msgs::action_msgs::msg::GoalInfo = perpetua_msgs::from_cdr(&bytes).ok()?;
    let ns = i64::from(info.stamp.sec) * 1_000_000_000 + i64::from(info.stamp.nanosec);
    Some(CancelTarget::from_request(info.goal_id.uuid, ns))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::action::GoalId;
    use ros2_client::builtin_interfaces::Time;

    fn request(id: GoalId, stamp_ns: i64) -> ros2_client::action_msgs::CancelGoalRequest {
        // Built as ros2-client's action client builds one.
        let info = GoalInfo { goal_id: id, stamp: Time::from_nanos(stamp_ns) };
        let bytes = perpetua_msgs::to_cdr(&info).unwrap();
        cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&bytes[4..]).unwrap().0
    }

    #[test]
    fn a_state_period_of_zero_publishes_at_every_tick_and_is_allowed() {
        // `perpetua bench --dds` measures latency with every tick's state.
        let spec = params().into_iter().find(|p| p.name == "state_period_s").unwrap();
        assert!(spec.check(&P::Double(0.0)).is_ok());
        assert!(spec.check(&P::Double(-0.1)).is_err());
        assert!(spec.check(&P::Double(f64::NAN)).is_err());
    }

    #[test]
    fn a_cancel_request_names_goals_as_the_action_protocol_says() {
        let (a, b) = (GoalId::new_random(), GoalId::new_random());
        let accepted = 5_000_000_000;
        let read = |id, ns| cancel_request_goal(&request(id, ns)).unwrap();
        let a_id = goal_id(a);
        assert!(read(GoalId::ZERO, 0).cancels(a_id, accepted), "all goals");
        assert!(read(a, 0).cancels(a_id, accepted) && !read(b, 0).cancels(a_id, accepted), "by id");
        assert!(read(GoalId::ZERO, 5_000_000_000).cancels(a_id, accepted), "accepted at the time");
        assert!(!read(GoalId::ZERO, 4_999_999_999).cancels(a_id, accepted), "accepted after it");
        assert!(read(b, 6_000_000_000).cancels(a_id, accepted), "another id, but accepted before the time");
        assert_eq!(read(a, 0).goal_id, Some(*a.uuid.as_bytes()));
    }
}
