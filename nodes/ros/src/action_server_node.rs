//! The `action_server` node: the laws of the environment
//! (perpetua-world's `ActionServer`) over DDS. It applies the laws at each
//! tick of the UAVs' poses, credits rewards (`uavN_reward_collected`),
//! publishes each UAV's state (`uav_N`), the bubbles and the markers,
//! serves `add_model`/`delete_model`, and executes each UAV's moves as the
//! `uav_N/move` action, sending the setpoints.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use nalgebra::Point3;
use perpetua_msgs::geometry_msgs::msg::{PointStamped, PoseStamped};
use perpetua_msgs::perpetua_msgs::action::{Move, Move_Feedback, Move_Goal, Move_Result};
use perpetua_msgs::perpetua_msgs::msg::{Bubbles, RewardCollected, UavState as UavStateMsg};
use perpetua_msgs::perpetua_msgs::srv::{
    AddModel, AddModel_Request, AddModel_Response, DeleteModel, DeleteModel_Request, DeleteModel_Response,
};
use perpetua_msgs::ros2::{action_type_name, service_type_name};
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_msgs::visualization_msgs::msg::MarkerArray;
use perpetua_world::{ActionServer, Move as GridMove, MoveEnd, MoveGoal, MoveResult, StateSpace};
use ros2_client::action::{ActionServerQosPolicies, GoalId};
use ros2_client::action_msgs::{GoalInfo, GoalStatus, GoalStatusArray, GoalStatusEnum};
use ros2_client::log::LogLevel;
use ros2_client::{ParameterValue as P, RmwRequestId};

use crate::graph::{
    header, latched_qos, point, point3, reward_topic, seconds, state_message, state_topic, stream_qos, time,
    uav_topic, EVENT_DEPTH,
};
use crate::runtime::{ParamSpec, RosNode};
use crate::{config_params, load_config, service_mapping};

/// The parameters of the action server.
pub fn params() -> Vec<ParamSpec> {
    let mut p = config_params();
    p.extend([
        ParamSpec::new("uavs", P::Integer(2), "number of UAVs"),
        ParamSpec::new(
            "service_mapping",
            P::String("enhanced".into()),
            "enhanced (Fast DDS, Jazzy's default) or cyclone",
        ),
        ParamSpec::new(
            "state_period_s",
            P::Double(perpetua_graph::messages::STATE_PERIOD_S),
            "publish each UAV's state at least this often, simulated s",
        ),
        ParamSpec::new(
            "lockstep",
            P::Boolean(false),
            "acknowledge each tick on tick_ack once the laws ran and every UAV whose move ended has its next goal",
        ),
        ParamSpec::new(
            "lockstep_goal_timeout_s",
            P::Double(5.0),
            "in lockstep, acknowledge a tick anyway after this many wall seconds without the goals",
        ),
    ]);
    p
}

type MoveServer = ros2_client::action::ActionServer<Move_Goal, Move_Result, Move_Feedback>;

/// One UAV's goal, from acceptance until its result has been fetched.
struct Goal {
    id: GoalId,
    accepted: ros2_client::builtin_interfaces::Time,
    status: GoalStatusEnum,
    result: Option<Move_Result>,
    result_requests: Vec<RmwRequestId>,
}

fn goal_of(msg: &Move_Goal, grid: &perpetua_world::Grid) -> Result<MoveGoal, String> {
    if msg.r#move.is_empty() {
        let p = point3(&msg.target);
        if !p.iter().all(|v| v.is_finite()) {
            return Err(format!("target {:?} is not finite", msg.target));
        }
        grid.cell_at(&p)
            .map(MoveGoal::Waypoint)
            .ok_or_else(|| format!("target {:?} is not a way-point of the grid", msg.target))
    } else {
        GridMove::from_name(&msg.r#move).map(MoveGoal::Step).ok_or_else(|| {
            format!(
                "unknown move '{}'; allowed: move_left, move_right, move_backward, move_forward, move_down, \
                 move_up, or an empty move with a target way-point",
                msg.r#move
            )
        })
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
    let space = StateSpace::new(&grid, config.world.bubbles.len()).expect("checked by the config loader");
    let mut core = ActionServer::new(&config.world, config.move_params(), n);

    let mut pose_subs = Vec::new();
    let mut setpoint_pubs = Vec::new();
    let mut state_pubs = Vec::new();
    let mut reward_pubs = Vec::new();
    let mut move_servers: Vec<MoveServer> = Vec::new();
    let service_qos = stream_qos(10);
    for uav in 0..n {
        pose_subs.push(ros.subscription::<PoseStamped>(&uav_topic(uav, "pose"), &stream_qos(10))?);
        setpoint_pubs.push(ros.publisher::<PointStamped>(&uav_topic(uav, "setpoint"), &latched_qos(1))?);
        state_pubs.push(ros.publisher::<UavStateMsg>(&state_topic(uav), &latched_qos(1))?);
        reward_pubs.push(ros.publisher::<RewardCollected>(&reward_topic(uav), &latched_qos(EVENT_DEPTH))?);
        let qos = ActionServerQosPolicies {
            goal_service: service_qos.clone(),
            result_service: service_qos.clone(),
            cancel_service: service_qos.clone(),
            feedback_publisher: stream_qos(1),
            status_publisher: latched_qos(1),
        };
        let name = ros.names.name(&uav_topic(uav, "move"))?;
        move_servers.push(ros.node.create_action_server::<Move_Goal, Move_Result, Move_Feedback>(
            mapping,
            &name,
            &action_type_name::<Move>(),
            qos,
        )?);
    }
    let ack_pub = ros.publisher::<Clock>("tick_ack", &stream_qos(10))?;
    let bubbles_pub = ros.publisher::<Bubbles>("bubbles", &latched_qos(1))?;
    let markers_pub = ros.publisher::<MarkerArray>("markers", &latched_qos(1))?;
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

    let mut latest: Vec<Option<(f64, Point3<f64>)>> = vec![None; n];
    let mut positions: Vec<Point3<f64>> = vec![Point3::origin(); n];
    let mut now = -1.0f64;
    let mut goals: Vec<Option<Goal>> = (0..n).map(|_| None).collect();
    let mut finished: Vec<VecDeque<Goal>> = (0..n).map(|_| VecDeque::new()).collect();
    let mut schedule = perpetua_graph::messages::PublishSchedule::new(n, ros.f64("state_period_s"));
    let mut bubbles_dirty = true;
    let lockstep = matches!(ros.param("lockstep"), P::Boolean(true));
    let goal_timeout = Duration::from_secs_f64(ros.f64("lockstep_goal_timeout_s").max(0.0));
    let mut pending_ack: Option<(f64, Instant)> = None;
    let mut acked = f64::NAN;
    // Where the scan of the current tick's finished moves goes on.
    let mut scan_from: Option<usize> = None;

    let publish_status = |server: &MoveServer, current: &Option<Goal>, done: &VecDeque<Goal>| {
        let list = current.iter().chain(done.iter()).map(|g| GoalStatus {
            goal_info: GoalInfo { goal_id: g.id, stamp: g.accepted },
            status: g.status,
        });
        let _ = server.send_goal_statuses(GoalStatusArray { status_list: list.collect() });
    };

    loop {
        let mut idle = true;
        // Poses: a tick is complete when every UAV has reported the same stamp.
        for (uav, sub) in pose_subs.iter().enumerate() {
            idle &= !ros.take_all(sub, &format!("pose of UAV {uav}"), |pose| {
                let p = point3(&pose.pose.position);
                if !p.iter().all(|v| v.is_finite()) {
                    return Err("not finite".into());
                }
                latest[uav] = Some((seconds(&pose.header.stamp), p));
                Ok(())
            });
        }
        let tick = match latest.first().copied().flatten() {
            Some((t, _)) if t > now && latest.iter().all(|l| l.is_some_and(|(lt, _)| lt == t)) => Some(t),
            Some((t, _)) if lockstep && t == acked && pending_ack.is_none() => {
                // The physics sent an acknowledged tick again: it missed the ack.
                let _ = ack_pub.publish(Clock { clock: time(t) });
                latest.iter_mut().for_each(|l| *l = None);
                None
            }
            _ => None,
        };
        if let Some(t) = tick {
            now = t;
            for (uav, l) in latest.iter().enumerate() {
                positions[uav] = l.expect("complete tick").1;
            }
            let laws = core.apply_laws(t, &positions);
            for pop in &laws.pops {
                let _ = reward_pubs[pop.uav].publish(perpetua_graph::messages::reward_message(&core, pop, t));
            }
            bubbles_dirty |= !laws.pops.is_empty() || !laws.relapses.is_empty();
            scan_from = Some(0);
        }

        if lockstep && tick.is_some() {
            pending_ack = Some((now, Instant::now()));
        }

        // The moves that end at this tick, finished in UAV order. In lockstep
        // the scan pauses after each until that UAV has its next goal and
        // its new state is out, as the in-process engine lets each UAV
        // decide before it finishes the next one's move: UAV 1 decides
        // knowing UAV 0's new target, and UAV 0 while UAV 1 still flies.
        let forced = pending_ack.is_some_and(|(_, since)| since.elapsed() > goal_timeout);
        let resume = match scan_from {
            Some(0) => true,
            Some(from) => !lockstep || forced || core.active_move(from - 1).is_some(),
            None => false,
        };
        if let Some(from) = scan_from.filter(|_| resume) {
            scan_from = None;
            let t = now;
            for uav in from..n {
                if let Some(result) = core.finish_move(uav, t, &positions) {
                    let status =
                        if result.success() { GoalStatusEnum::Succeeded } else { GoalStatusEnum::Aborted };
                    if !result.success() {
                        ros.log(LogLevel::Warn, &format!("UAV {uav}: {}", result.message));
                    }
                    complete(
                        &grid,
                        &space,
                        uav,
                        t,
                        &positions,
                        &mut goals[uav],
                        &mut finished[uav],
                        &move_servers[uav],
                        status,
                        &result,
                    );
                    publish_status(&move_servers[uav], &goals[uav], &finished[uav]);
                    if lockstep && !forced && uav + 1 < n {
                        scan_from = Some(uav + 1);
                        break;
                    }
                } else if let (Some(g), Some((p, left))) = (&goals[uav], core.feedback(uav, &positions)) {
                    let _ = move_servers[uav]
                        .send_feedback(g.id, Move_Feedback { position: point(&p), distance_left: left });
                }
            }
        }

        // Goals, results and cancels of each UAV's move action.
        for uav in 0..n {
            let server = &move_servers[uav];
            while let Ok(Some((req_id, request))) = server.receive_goal() {
                idle = false;
                let verdict = if now < 0.0 {
                    Err("no pose received yet from the physics node".to_owned())
                } else {
                    goal_of(&request.goal, &grid)
                        .and_then(|g| core.start_move(uav, g, now, &positions).map_err(|e| e.to_string()))
                };
                let stamp =
                    ros2_client::builtin_interfaces::Time::from_nanos((now.max(0.0) * 1e9).round() as i64);
                match verdict {
                    Ok(setpoint) => {
                        let _ = setpoint_pubs[uav]
                            .publish(PointStamped { header: header(now), point: point(&setpoint) });
                        let _ = server.send_goal_response(
                            req_id,
                            ros2_client::action::SendGoalResponse { accepted: true, stamp },
                        );
                        goals[uav] = Some(Goal {
                            id: request.goal_id,
                            accepted: stamp,
                            status: GoalStatusEnum::Executing,
                            result: None,
                            result_requests: Vec::new(),
                        });
                    }
                    Err(reason) => {
                        ros.log(LogLevel::Warn, &format!("rejected a move goal for UAV {uav}: {reason}"));
                        let _ = server.send_goal_response(
                            req_id,
                            ros2_client::action::SendGoalResponse { accepted: false, stamp },
                        );
                    }
                }
                publish_status(server, &goals[uav], &finished[uav]);
            }
            while let Ok(Some((req_id, request))) = server.receive_result_request() {
                idle = false;
                let key = request.goal_id;
                if let Some(g) = goals[uav].as_mut().filter(|g| g.id == key) {
                    g.result_requests.push(req_id);
                } else if let Some(g) = finished[uav].iter().find(|g| g.id == key) {
                    let result = g.result.clone().unwrap_or_default();
                    let _ = server.send_result(
                        req_id,
                        ros2_client::action::GetResultResponse { status: g.status, result },
                    );
                } else {
                    let _ = server.send_result(
                        req_id,
                        ros2_client::action::GetResultResponse {
                            status: GoalStatusEnum::Unknown,
                            result: Move_Result::default(),
                        },
                    );
                }
            }
            while let Ok(Some((req_id, request))) = server.receive_cancel_request() {
                idle = false;
                use ros2_client::action_msgs::{CancelGoalResponse, CancelGoalResponseEnum as Code};
                let Some(named) = cancel_request_goal(&request) else {
                    ros.log(
                        LogLevel::Warn,
                        &format!("dropped a cancel request for UAV {uav}: not decodable"),
                    );
                    continue;
                };
                // One goal at a time per UAV: the current one, if the
                // request names it (by id, by time, or all goals).
                let current = goals[uav].as_ref().filter(|g| named.cancels(g.id, g.accepted));
                let named_current = current.map(|g| (g.id, g.accepted));
                let canceled = named_current.and_then(|g| Some((g, core.cancel_move(uav, now, &positions)?)));
                let response = match canceled {
                    Some(((goal_id, stamp), (result, hold))) => {
                        let _ = setpoint_pubs[uav]
                            .publish(PointStamped { header: header(now), point: point(&hold) });
                        complete(
                            &grid,
                            &space,
                            uav,
                            now,
                            &positions,
                            &mut goals[uav],
                            &mut finished[uav],
                            server,
                            GoalStatusEnum::Canceled,
                            &result,
                        );
                        CancelGoalResponse {
                            return_code: Code::None,
                            goals_canceling: vec![GoalInfo { goal_id, stamp }],
                        }
                    }
                    // As rcl answers: a named goal that already ended, one
                    // never seen, or nothing to cancel.
                    None => {
                        let return_code = match named.goal_id {
                            Some(id) if finished[uav].iter().any(|g| *g.id.uuid.as_bytes() == id) => {
                                Code::GoalTerminated
                            }
                            Some(_) => Code::UnknownGoal,
                            None => Code::Rejected,
                        };
                        CancelGoalResponse { return_code, goals_canceling: vec![] }
                    }
                };
                let _ = server.send_cancel_response(req_id, response);
                publish_status(server, &goals[uav], &finished[uav]);
            }
        }

        if let Some((t, since)) = pending_ack.filter(|_| scan_from.is_none()) {
            let all_moving = (0..n).all(|u| core.active_move(u).is_some());
            if all_moving || since.elapsed() > goal_timeout {
                if !all_moving {
                    ros.log(
                        LogLevel::Warn,
                        &format!("lockstep: acknowledging t = {t:.2} s without every UAV's next goal"),
                    );
                }
                let _ = ack_pub.publish(Clock { clock: time(t) });
                pending_ack = None;
                acked = t;
            }
        }

        // The bubble services.
        while let Ok(Some((req_id, request))) = delete_server.receive_request() {
            idle = false;
            let t = now.max(0.0);
            let response = match core.world_mut().delete_model(&request.name, t) {
                Ok(_) => {
                    bubbles_dirty = true;
                    DeleteModel_Response {
                        success: true,
                        status_message: format!("deleted '{}'", request.name),
                    }
                }
                Err(why) => DeleteModel_Response { success: false, status_message: why },
            };
            let _ = delete_server.send_response(req_id, response);
        }
        while let Ok(Some((req_id, request))) = add_server.receive_request() {
            idle = false;
            let position =
                request.has_position.then_some([request.position.x, request.position.y, request.position.z]);
            let response = match core.world_mut().add_model(&request.name, position) {
                Ok(_) => {
                    bubbles_dirty = true;
                    AddModel_Response { success: true, status_message: format!("added '{}'", request.name) }
                }
                Err(why) => AddModel_Response { success: false, status_message: why },
            };
            let _ = add_server.send_response(req_id, response);
        }

        // State, bubbles and markers: only when a tick, a goal or a service
        // changed something (time only moves with the ticks).
        if now >= 0.0 && (tick.is_some() || !idle) {
            for (uav, publisher) in state_pubs.iter().enumerate() {
                let msg = perpetua_graph::messages::state_update(&core, &space, uav, now, &positions);
                if let Some(msg) = schedule.state(uav, msg, now) {
                    let _ = publisher.publish(msg.clone());
                }
            }
            if schedule.bubbles(now, bubbles_dirty) {
                let _ = bubbles_pub.publish(perpetua_graph::messages::bubbles(core.world(), now));
                bubbles_dirty = false;
            }
            if schedule.markers(now) {
                let _ = markers_pub.publish(perpetua_graph::messages::markers(core.world(), &positions, now));
            }
        }
        if idle && tick.is_none() {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

/// Ends a UAV's goal with `status` and `result`, answering any result
/// requests already waiting.
#[allow(clippy::too_many_arguments)]
fn complete(
    grid: &perpetua_world::Grid,
    space: &StateSpace,
    uav: usize,
    t: f64,
    positions: &[Point3<f64>],
    current: &mut Option<Goal>,
    done: &mut VecDeque<Goal>,
    server: &MoveServer,
    status: GoalStatusEnum,
    result: &MoveResult,
) {
    let Some(mut g) = current.take() else { return };
    let message = match result.end {
        MoveEnd::Reached | MoveEnd::TimedOut => result.message.clone(),
        MoveEnd::Canceled => "canceled".to_owned(),
    };
    let msg = Move_Result {
        success: result.success(),
        message,
        reward: result.reward,
        state: state_message(grid, uav, t, &positions[uav], &result.state, space.index(&result.state), None),
    };
    for req in g.result_requests.drain(..) {
        let _ =
            server.send_result(req, ros2_client::action::GetResultResponse { status, result: msg.clone() });
    }
    g.status = status;
    g.result = Some(msg);
    // Keep the last few results for late result requests.
    if done.len() >= 16 {
        done.pop_front();
    }
    done.push_back(g);
}

/// What a cancel request names, as the ROS 2 action protocol reads it:
/// a goal id (none: every goal) and a time (none: whenever accepted).
#[derive(Debug, Clone, Copy, PartialEq)]
struct CancelTarget {
    goal_id: Option<[u8; 16]>,
    accepted_up_to_ns: Option<i64>,
}

impl CancelTarget {
    /// Whether the request cancels the goal `id` accepted at `accepted`:
    /// both zero cancels all; an id cancels that goal; a time cancels the
    /// goals accepted at or before it; both, either.
    fn cancels(&self, id: GoalId, accepted: ros2_client::builtin_interfaces::Time) -> bool {
        match (self.goal_id, self.accepted_up_to_ns) {
            (None, None) => true,
            (named, up_to) => {
                named == Some(*id.uuid.as_bytes()) || up_to.is_some_and(|t| accepted.to_nanos() <= t)
            }
        }
    }
}

/// The goal info of a cancel request. ros2-client keeps the request's
/// field private, but the request is a `GoalInfo` on the wire: encode it
/// and read it back as perpetua-msgs' `action_msgs/msg/GoalInfo`.
fn cancel_request_goal(request: &ros2_client::action_msgs::CancelGoalRequest) -> Option<CancelTarget> {
    let bytes = perpetua_msgs::to_cdr(request).ok()?;
    let info: perpetua_msgs::action_msgs::msg::GoalInfo = perpetua_msgs::from_cdr(&bytes).ok()?;
    let ns = i64::from(info.stamp.sec) * 1_000_000_000 + i64::from(info.stamp.nanosec);
    Some(CancelTarget {
        goal_id: Some(info.goal_id.uuid).filter(|id| *id != [0; 16]),
        accepted_up_to_ns: Some(ns).filter(|&t| t != 0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::builtin_interfaces::Time;

    fn request(id: GoalId, stamp_ns: i64) -> ros2_client::action_msgs::CancelGoalRequest {
        // Built as ros2-client's action client builds one.
        let info = GoalInfo { goal_id: id, stamp: Time::from_nanos(stamp_ns) };
        let bytes = perpetua_msgs::to_cdr(&info).unwrap();
        cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&bytes[4..]).unwrap().0
    }

    #[test]
    fn a_cancel_request_names_goals_as_the_action_protocol_says() {
        let (a, b) = (GoalId::new_random(), GoalId::new_random());
        let accepted = Time::from_nanos(5_000_000_000);
        let read = |id, ns| cancel_request_goal(&request(id, ns)).unwrap();
        assert!(read(GoalId::ZERO, 0).cancels(a, accepted), "all goals");
        assert!(read(a, 0).cancels(a, accepted) && !read(b, 0).cancels(a, accepted), "by id");
        assert!(read(GoalId::ZERO, 5_000_000_000).cancels(a, accepted), "accepted at the time");
        assert!(!read(GoalId::ZERO, 4_999_999_999).cancels(a, accepted), "accepted after it");
        assert!(read(b, 6_000_000_000).cancels(a, accepted), "another id, but accepted before the time");
        assert_eq!(read(a, 0).goal_id, Some(*a.uuid.as_bytes()));
    }
}
