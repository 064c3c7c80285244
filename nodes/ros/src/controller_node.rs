//! The `uav_controller` node: one UAV's agent (perpetua-agent's
//! `Controller`) over DDS. It reads every UAV's state (`uav_N`), sends its
//! UAV's moves as goals of the `uav_N/move` action, learns from each
//! result (the reward credited and the state reached) and publishes its
//! learning telemetry once per decision.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};
use perpetua_agent::{Algorithm, Controller, Decision};
use perpetua_msgs::perpetua_msgs::action::{Move, Move_Feedback, Move_Goal, Move_Result};
use perpetua_msgs::perpetua_msgs::msg::{LearningTelemetry, UavState as UavStateMsg};
use perpetua_msgs::ros2::action_type_name;
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_world::{OtherUav, StateSpace, UavState};
use ros2_client::action::{ActionClientQosPolicies, GoalId};
use ros2_client::log::LogLevel;
use ros2_client::{ParameterValue as P, RmwRequestId};

use crate::graph::{
    latched_qos, point3, seconds, state_of_message, state_topic, stream_qos, uav_topic, EVENT_DEPTH,
};
use crate::runtime::{ParamSpec, RosNode};
use crate::{config_params, load_config, service_mapping};

/// The parameters of a controller.
pub fn params() -> Vec<ParamSpec> {
    let mut p = config_params();
    p.extend([
        ParamSpec::new("uav_id", P::Integer(0), "the UAV this controller flies"),
        ParamSpec::new("uavs", P::Integer(2), "number of UAVs"),
        ParamSpec::new("algorithm", P::String("q_htn".into()), "q, q_htn, random or htn_only"),
        ParamSpec::new("seed", P::Integer(1), "seeds this agent's random stream"),
        ParamSpec::new(
            "service_mapping",
            P::String("enhanced".into()),
            "enhanced (Fast DDS, Jazzy's default) or cyclone",
        ),
        ParamSpec::new(
            "lockstep",
            P::Boolean(false),
            "decide first only once every lower-numbered UAV is moving, as the in-process engine does",
        ),
    ]);
    p
}

type MoveClient = ros2_client::action::ActionClient<Move_Goal, Move_Result, Move_Feedback>;

enum Phase {
    /// Waiting for this UAV's state before the first decision.
    Start,
    /// The goal was sent; waiting for it to be accepted.
    Sent { request: RmwRequestId, goal: GoalId, decision: Decision, state_index: u64, at: Instant },
    /// Accepted; waiting for the result.
    Running { request: RmwRequestId, at: Instant },
    /// Rejected: decide again after a pause.
    Retry { at: Instant },
}

/// Runs the controller until it is stopped.
pub fn run(args: Vec<String>) -> anyhow::Result<()> {
    let mut ros = RosNode::start("uav_controller", &params(), args)?;
    let config = load_config(&ros)?;
    let n = usize::try_from(ros.i64("uavs"))
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| anyhow!("parameter 'uavs' must be at least 1"))?;
    let uav = usize::try_from(ros.i64("uav_id")).ok().filter(|&u| u < n).ok_or_else(|| {
        anyhow!("parameter 'uav_id' is {}; it must be from 0 to {}", ros.i64("uav_id"), n - 1)
    })?;
    let algorithm =
        Algorithm::from_name(&ros.string("algorithm")).map_err(|e| anyhow!("parameter 'algorithm': {e}"))?;
    let mapping = service_mapping(&ros.string("service_mapping"))?;
    let lockstep = matches!(ros.param("lockstep"), P::Boolean(true));
    let grid = config.world.grid.clone();
    let bubbles = config.world.bubbles.len();
    let space = StateSpace::new(&grid, bubbles).expect("checked by the config loader");
    let mut controller = Controller::new(uav, algorithm, config.agent, &config.world, ros.i64("seed") as u64);

    let mut state_subs = Vec::new();
    for j in 0..n {
        state_subs.push(ros.subscription::<UavStateMsg>(&state_topic(j), &latched_qos(1))?);
    }
    let clock_sub = ros.subscription::<Clock>("clock", &stream_qos(10))?;
    let telemetry_pub =
        ros.publisher::<LearningTelemetry>(&uav_topic(uav, "telemetry"), &latched_qos(EVENT_DEPTH))?;
    let service_qos = stream_qos(10);
    let name = ros.names.name(&uav_topic(uav, "move"))?;
    let client: MoveClient = ros.node.create_action_client(
        mapping,
        &name,
        &action_type_name::<Move>(),
        ActionClientQosPolicies {
            goal_service: service_qos.clone(),
            result_service: service_qos.clone(),
            cancel_service: service_qos,
            feedback_subscription: stream_qos(1),
            status_subscription: latched_qos(1),
        },
    )?;
    ros.log(LogLevel::Info, &format!("UAV {uav}, algorithm {algorithm}"));

    let mut states: Vec<Option<UavStateMsg>> = vec![None; n];
    let mut sim_now = 0.0;
    let mut phase = Phase::Start;
    let take_states = |ros: &RosNode, states: &mut Vec<Option<UavStateMsg>>| {
        let mut any = false;
        for (j, sub) in state_subs.iter().enumerate() {
            any |= ros.take_all(sub, &format!("state of UAV {j}"), |m| {
                state_of_message(&grid, bubbles, &m)?;
                states[j] = Some(m);
                Ok(())
            });
        }
        any
    };
    loop {
        let mut idle = !take_states(&ros, &mut states);
        while let Ok(Some((c, _))) = clock_sub.take() {
            sim_now = seconds(&c.clock);
        }
        let others = |states: &[Option<UavStateMsg>]| -> Vec<OtherUav> {
            states
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != uav)
                .filter_map(|(j, m)| {
                    let m = m.as_ref()?;
                    Some(OtherUav {
                        uav: j,
                        waypoint: grid.cell_at(&point3(&m.waypoint))?,
                        target: if m.moving { grid.cell_at(&point3(&m.target)) } else { None },
                    })
                })
                .collect()
        };
        let send = |controller: &mut Controller, state: &UavState, t: f64, states: &[Option<UavStateMsg>]| {
            let decision = controller.decide(t, state, &others(states));
            let goal = Move_Goal { r#move: decision.mv.name().to_owned(), ..Default::default() };
            (decision, client.send_goal(goal))
        };
        let mut next: Option<(UavState, f64)> = None;
        match &phase {
            Phase::Start | Phase::Retry { .. } => {
                let ready = match &phase {
                    Phase::Retry { at } => at.elapsed() > Duration::from_millis(100),
                    _ => true,
                };
                // In lockstep the UAVs decide first in id order, each
                // knowing the targets of those before it.
                let my_turn = !lockstep
                    || !matches!(phase, Phase::Start)
                    || (0..uav).all(|j| states[j].as_ref().is_some_and(|m| m.moving))
                        && states.iter().all(Option::is_some);
                if let (true, true, Some(m)) = (ready, my_turn, &states[uav]) {
                    if !m.moving {
                        let state = state_of_message(&grid, bubbles, m).expect("checked on receipt");
                        next = Some((state, seconds(&m.header.stamp).max(sim_now)));
                    }
                }
            }
            Phase::Sent { request, goal, decision, state_index, at } => match client
                .receive_goal_response(*request)
            {
                Ok(Some(response)) if response.accepted => {
                    idle = false;
                    let request =
                        client.request_result(*goal).map_err(|e| anyhow!("requesting a result: {e:?}"))?;
                    publish_telemetry(
                        &telemetry_pub,
                        &controller,
                        uav,
                        algorithm,
                        decision,
                        sim_now,
                        *state_index,
                    );
                    phase = Phase::Running { request, at: Instant::now() };
                }
                Ok(Some(_)) => {
                    // The action server logged why to /rosout; decide again.
                    phase = Phase::Retry { at: Instant::now() };
                    controller.abandon();
                }
                Ok(None) if at.elapsed() > Duration::from_secs(2) => {
                    ros.log(LogLevel::Warn, "no answer to a move goal in 2 s; sending it again");
                    phase = Phase::Retry { at: Instant::now() };
                    controller.abandon();
                }
                Ok(None) => {}
                Err(e) => bail!("reading a goal response: {e:?}"),
            },
            Phase::Running { request, at } => match client.receive_result(*request) {
                Ok(Some((_status, result))) => {
                    idle = false;
                    match state_of_message(&grid, bubbles, &result.state) {
                        Ok(reached) => {
                            controller.learn(result.reward, &reached);
                            next = Some((reached, seconds(&result.state.header.stamp)));
                        }
                        Err(why) => {
                            ros.log(LogLevel::Warn, &format!("dropped a malformed move result: {why}"));
                            phase = Phase::Retry { at: Instant::now() };
                        }
                    }
                }
                Ok(None) if at.elapsed() > Duration::from_secs(60) => {
                    bail!("no result for a move in 60 s of wall time; is the action server running?")
                }
                Ok(None) => {}
                Err(e) => bail!("reading a move result: {e:?}"),
            },
        }
        if let Some((state, t)) = next {
            // The action server publishes another UAV's new target before
            // it releases the result that lets this one decide: take what
            // came in meanwhile.
            take_states(&ros, &mut states);
            let (decision, sent) = send(&mut controller, &state, t, &states);
            match sent {
                Ok((request, goal)) => {
                    phase = Phase::Sent {
                        request,
                        goal,
                        decision,
                        state_index: space.index(&state),
                        at: Instant::now(),
                    }
                }
                Err(e) => bail!("sending a move goal: {e:?}"),
            }
            idle = false;
        }
        if idle {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

fn publish_telemetry(
    publisher: &ros2_client::Publisher<LearningTelemetry>,
    controller: &Controller,
    uav: usize,
    algorithm: Algorithm,
    decision: &Decision,
    t: f64,
    state_index: u64,
) {
    let msg = perpetua_graph::messages::telemetry_message(
        uav,
        algorithm,
        decision,
        controller.telemetry(),
        t,
        state_index,
    );
    let _ = publisher.publish(msg);
}
