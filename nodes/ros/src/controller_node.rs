//! The `uav_controller` node: one UAV's agent (perpetua-agent's
//! `Controller`) over DDS. It reads every UAV's state (`uav_N`), sends its
//! UAV's moves as goals of the `uav_N/move` action, learns from each
//! result (the reward credited and the state reached) and publishes its
//! learning telemetry once per decision.

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use futures::StreamExt as _;

use anyhow::anyhow;
use perpetua_agent::{Algorithm, Controller, ControllerOptions, ControllerOutput, ControllerProtocol};
use perpetua_msgs::perpetua_msgs::action::{Move, Move_Feedback, Move_Goal, Move_Result};
use perpetua_msgs::perpetua_msgs::msg::{LearningTelemetry, UavState as UavStateMsg};
use perpetua_msgs::ros2::action_type_name;
use perpetua_msgs::rosgraph_msgs::msg::Clock;
use perpetua_world::{Grid, StateSpace, StateUpdate};
use ros2_client::action::{ActionClientQosPolicies, SendGoalRequest};
use ros2_client::action_msgs::GoalStatusEnum;
use ros2_client::log::LogLevel;
use ros2_client::ParameterValue as P;

use crate::checkpoint::Checkpoint;
use crate::graph::{
    clock_reader_qos, latched_qos, point3, ros_goal_id, seconds, state_of_message, state_topic, stream_qos,
    uav_topic, EVENT_DEPTH,
};
use crate::hop_trace::{self, Step};
use crate::runtime::{self, Allowed, ParamSpec, RosNode};
use crate::{config_params, load_config, service_mapping, MAX_UAVS, SERVICE_MAPPINGS};

/// The parameters of a controller.
pub fn params() -> Vec<ParamSpec> {
    let mut p = config_params();
    p.extend([
        ParamSpec::new("uav_id", P::Integer(0), "the UAV this controller flies (below uavs)")
            .allowed(Allowed::Integers(0, MAX_UAVS - 1)),
        ParamSpec::new("uavs", P::Integer(2), "number of UAVs").allowed(Allowed::Integers(1, MAX_UAVS)),
        ParamSpec::new("algorithm", P::String("q_htn".into()), "q, q_htn, random or htn_only")
            .allowed(Allowed::Words(&["q", "q_htn", "random", "htn_only"])),
        ParamSpec::new("seed", P::Integer(1), "seeds this agent's random stream"),
        ParamSpec::new(
            "service_mapping",
            P::String("enhanced".into()),
            "enhanced (Fast DDS, Jazzy's default) or cyclone",
        )
        .allowed(Allowed::Words(SERVICE_MAPPINGS)),
        ParamSpec::new(
            "lockstep",
            P::Boolean(false),
            "decide first only once every lower-numbered UAV is moving, as the in-process engine does",
        ),
        crate::checkpoint::param(),
    ]);
    p
}

type MoveClient = ros2_client::action::ActionClient<Move_Goal, Move_Result, Move_Feedback>;

/// A state message as the protocol takes it, or why it is malformed.
fn update_of_message(
    grid: &Grid,
    space: &StateSpace,
    bubbles: usize,
    m: &UavStateMsg,
) -> Result<StateUpdate, String> {
    let state = state_of_message(grid, bubbles, m)?;
    let target = if m.moving {
        Some(
            grid.cell_at(&point3(&m.target))
                .ok_or_else(|| format!("target {:?} is not on the grid", m.target))?,
        )
    } else {
        None
    };
    Ok(StateUpdate {
        uav: m.uav_id as usize,
        t: seconds(&m.header.stamp),
        waypoint: state.waypoint,
        state_index: space.index(&state),
        target,
    })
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
    let controller = Controller::new(uav, algorithm, config.agent, &config.world, ros.i64("seed") as u64);
    let options = ControllerOptions { lockstep, goal_id_nonce: nonce(), ..ControllerOptions::default() };
    let mut protocol = ControllerProtocol::new(controller, space.clone(), n, options);
    let mut checkpoint = match Checkpoint::open::<ControllerProtocol>(&ros, "uav_controller")? {
        None => None,
        Some((checkpoint, None)) => Some(checkpoint),
        Some((checkpoint, Some(saved))) => {
            let Some(t) = saved.controller().filter(|_| saved.uav() == uav).map(|c| *c.telemetry()) else {
                anyhow::bail!("checkpoint {} holds no agent of UAV {uav}", checkpoint.path().display());
            };
            ros.log(
                LogLevel::Info,
                &format!(
                    "resuming the episode from checkpoint {}: {} decisions, cumulative reward {:.4}, {} states visited",
                    checkpoint.path().display(),
                    t.decisions,
                    t.cumulative_reward,
                    t.states_visited
                ),
            );
            protocol = saved;
            protocol.resume();
            Some(checkpoint)
        }
    };

    let mut state_subs = Vec::new();
    for j in 0..n {
        state_subs.push(ros.subscription::<UavStateMsg>(&state_topic(j), &latched_qos(1))?);
    }
    // The clock times retries after a refused or lost goal; lockstep retries
    // at once, and its clock ticks thousands of times a second: not read.
    let clock_sub =
        if lockstep { None } else { Some(ros.subscription::<Clock>("clock", &clock_reader_qos())?) };
    let telemetry_pub =
        ros.publisher::<LearningTelemetry>(&uav_topic(uav, "telemetry"), &latched_qos(EVENT_DEPTH))?;
    let service_qos = stream_qos(10);
    let name = ros.names.name(&uav_topic(uav, "move"))?;
    let action_name = name.to_string();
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

    let mut stop = ros.stop_requests();
    let ros = &ros;
    // A state that arrived is handed to the protocol; a malformed one is
    // dropped with a warning.
    let apply_state = |protocol: &mut ControllerProtocol, j: usize, m: UavStateMsg| {
        let update = update_of_message(&grid, &space, bubbles, &m)?;
        if update.uav != j {
            return Err(format!("uav_id {} on the topic of UAV {j}", update.uav));
        }
        protocol.handle_state(update);
        Ok(())
    };
    runtime::block_on(async {
        // Goals go out once the action's goal and result services have
        // matched (a first request into an unmatched service is lost).
        let services = futures::future::join(
            client.goal_client().wait_for_service(&ros.node),
            client.result_client().wait_for_service(&ros.node),
        );
        if let Err(stop) = ros
            .wait_matched(
                "the move action's goal and result services (the action server)",
                services,
                &mut stop,
            )
            .await
        {
            return stop.end(ros);
        }
        let mut states = runtime::indexed_samples(&state_subs);
        let mut clock = runtime::optional_samples(clock_sub.as_ref());
        let mut in_flight = InFlight::None;
        // A request that gets no answer is asked again, more and more
        // rarely: the action server may be gone (and come back from its
        // checkpoint) or the request lost. The server takes a goal it
        // knows as the one it has, so nothing runs twice; and no wall-clock
        // deadline ends the episode.
        let mut silence = Silence::new(action_name.clone());
        loop {
            let ask_again_at = silence.ask_again_at(&in_flight);
            tokio::select! {
                stop = &mut stop => return stop.end(ros),
                Some((j, sample)) = states.next() => {
                    silence.state();
                    ros.accept_sample(sample, format_args!("state of UAV {j}"), |m| apply_state(&mut protocol, j, m));
                }
                // Only a retry waits for the clock: read it then, and let
                // its reader keep just the latest tick meanwhile (no wake-up
                // per tick).
                Some(sample) = clock.next(), if protocol.poll_timeout().is_some() => {
                    ros.accept_sample(sample, format_args!("/clock"), |c| {
                        protocol.handle_timeout(seconds(&c.clock));
                        Ok(())
                    });
                }
                answer = in_flight.answer() => match answer {
                    Answer::Goal(response) => {
                        silence.answered(ros);
                        in_flight = InFlight::None;
                        protocol.handle_goal_response(response.accepted);
                    }
                    Answer::Result(result) => {
                        hop_trace::stamp(Step::ResultIn, uav, seconds(&result.state.header.stamp));
                        silence.answered(ros);
                        in_flight = InFlight::None;
                        // The action server publishes another UAV's new
                        // target before it releases the result that lets this
                        // one decide: take what came in meanwhile.
                        for (j, sub) in state_subs.iter().enumerate() {
                            ros.take_waiting(sub, format_args!("state of UAV {j}"), |m| apply_state(&mut protocol, j, m));
                        }
                        match state_of_message(&grid, bubbles, &result.state) {
                            Ok(reached) => protocol.handle_result(
                                result.reward,
                                reached,
                                seconds(&result.state.header.stamp),
                            ),
                            Err(why) => {
                                protocol.handle_goal_lost(&format!("dropped a malformed move result: {why}"))
                            }
                        }
                    }
                    Answer::Failed(why) => {
                        silence.answered(ros);
                        in_flight = InFlight::None;
                        protocol.handle_goal_lost(&why);
                    }
                },
                _ = runtime::deadline(ask_again_at) => {
                    silence.asked_again(ros, &in_flight);
                    in_flight = std::mem::replace(&mut in_flight, InFlight::None).again(&client);
                }
            }
            while let Some(out) = protocol.poll_output() {
                match out {
                    ControllerOutput::SendGoal { mv, goal } => {
                        hop_trace::stamp(Step::GoalOut, uav, 0.0);
                        let request = Move_Goal { r#move: mv.name().to_owned(), ..Default::default() };
                        in_flight = InFlight::Sent { goal, request, answer: None }.again(&client);
                        silence.asking(&in_flight);
                    }
                    ControllerOutput::AwaitResult { goal } => {
                        in_flight = InFlight::Running { goal, answer: None }.again(&client);
                        silence.asking(&in_flight);
                    }
                    ControllerOutput::Telemetry { t, decision, state_index, telemetry } => {
                        let msg = perpetua_graph::messages::telemetry_message(
                            uav,
                            algorithm,
                            &decision,
                            &telemetry,
                            t,
                            state_index,
                        );
                        if let Err(e) = telemetry_pub.publish(msg) {
                            ros.log(LogLevel::Warn, &format!("publishing telemetry failed: {e:?}"));
                        }
                    }
                    ControllerOutput::Log { severity, message } => ros.log_severity(severity, &message),
                }
            }
            // Before the goal goes out (futures run when polled): a node
            // restarted from here sends it again, under its id.
            if let Some(checkpoint) = &mut checkpoint {
                checkpoint.write(ros, protocol.revision(), &protocol);
            }
        }
    })?
}

/// A number of this process's own, from the standard library's randomly
/// keyed hasher: the goal ids' nonce.
fn nonce() -> u64 {
    use std::hash::{BuildHasher as _, Hasher as _};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    h.finish()
}

/// A goal is answered at once: asked again after 0.5 s, then twice as
/// long each time up to 4 s; said on /rosout after 2 s.
const GOAL_WAITS: (Duration, Duration) = (Duration::from_millis(500), Duration::from_secs(4));
const SAY_GOAL_SILENCE_AFTER: Duration = Duration::from_secs(2);
/// A result comes when the move ends, seconds later: asked again after
/// 2 s, then up to every 8 s (a server restarted from its checkpoint lost
/// the request); said only when no state has come either for 10 s.
const RESULT_WAITS: (Duration, Duration) = (Duration::from_secs(2), Duration::from_secs(8));
const SAY_SERVER_SILENCE_AFTER: Duration = Duration::from_secs(10);

/// How long the request in flight has gone unanswered, and when to ask
/// again.
struct Silence {
    /// The action's name, to say whose server is silent.
    action: String,
    /// When the request was first sent, and last sent.
    first: tokio::time::Instant,
    last: tokio::time::Instant,
    wait: Duration,
    longest: Duration,
    said: bool,
    /// When the last UAV state came: the action server publishes them
    /// while it runs.
    last_state: tokio::time::Instant,
}

impl Silence {
    fn new(action: String) -> Self {
        let now = tokio::time::Instant::now();
        let (wait, longest) = GOAL_WAITS;
        Self { action, first: now, last: now, wait, longest, said: false, last_state: now }
    }

    /// A request goes out now.
    fn asking(&mut self, in_flight: &InFlight) {
        let now = tokio::time::Instant::now();
        (self.first, self.last) = (now, now);
        (self.wait, self.longest) = match in_flight {
            InFlight::Running { .. } => RESULT_WAITS,
            _ => GOAL_WAITS,
        };
    }

    /// A state came.
    fn state(&mut self) {
        self.last_state = tokio::time::Instant::now();
    }

    /// When to send the request in flight again, if one is.
    fn ask_again_at(&self, in_flight: &InFlight) -> Option<tokio::time::Instant> {
        match in_flight {
            InFlight::None => None,
            _ => Some(self.last + self.wait),
        }
    }

    fn asked_again(&mut self, ros: &RosNode, in_flight: &InFlight) {
        let silent = match in_flight {
            InFlight::Sent { .. } => Some(self.first.elapsed())
                .filter(|s| *s >= SAY_GOAL_SILENCE_AFTER)
                .map(|s| (s, "a move goal")),
            _ => Some(self.last_state.elapsed())
                .filter(|s| *s >= SAY_SERVER_SILENCE_AFTER)
                .map(|s| (s, "a move result, nor published any state,")),
        };
        if let Some((s, what)) = silent.filter(|_| !self.said) {
            self.said = true;
            ros.log(
                LogLevel::Warn,
                &format!(
                    "the action server of {} has not answered {what} for {:.0} s of wall time; \
                     waiting for it, asking again",
                    self.action,
                    s.as_secs_f64()
                ),
            );
        }
        self.last = tokio::time::Instant::now();
        self.wait = (self.wait * 2).min(self.longest);
    }

    fn answered(&mut self, ros: &RosNode) {
        if std::mem::take(&mut self.said) {
            ros.log(LogLevel::Info, "the action server answers again");
        }
    }
}

type GoalAnswer<'a> = Pin<
    Box<
        dyn Future<
                Output = Result<
                    ros2_client::action::SendGoalResponse,
                    ros2_client::service::CallServiceError<()>,
                >,
            > + 'a,
    >,
>;
type ResultAnswer<'a> = Pin<
    Box<
        dyn Future<Output = Result<(GoalStatusEnum, Move_Result), ros2_client::service::CallServiceError<()>>>
            + 'a,
    >,
>;

/// Where the goal is on the wire: the answer awaited.
enum InFlight<'a> {
    /// Nothing sent.
    None,
    /// Goal `goal` was sent; waiting for its answer.
    Sent { goal: perpetua_world::GoalId, request: Move_Goal, answer: Option<GoalAnswer<'a>> },
    /// Accepted; waiting for the result.
    Running { goal: perpetua_world::GoalId, answer: Option<ResultAnswer<'a>> },
}

/// What came back for the goal in flight.
enum Answer {
    Goal(ros2_client::action::SendGoalResponse),
    Result(Move_Result),
    Failed(String),
}

impl<'a> InFlight<'a> {
    /// The request in flight, sent (again): a new call in place of the one
    /// awaited, whose late answer ros2-client drops as not for it.
    fn again(self, client: &'a MoveClient) -> Self {
        match self {
            InFlight::None => InFlight::None,
            InFlight::Sent { goal, request, .. } => {
                let call = SendGoalRequest { goal_id: ros_goal_id(goal), goal: request.clone() };
                let answer: GoalAnswer<'a> = Box::pin(client.goal_client().async_call_service(call));
                InFlight::Sent { goal, request, answer: Some(answer) }
            }
            InFlight::Running { goal, .. } => {
                let answer: ResultAnswer<'a> = Box::pin(client.async_request_result(ros_goal_id(goal)));
                InFlight::Running { goal, answer: Some(answer) }
            }
        }
    }

    /// The next answer; pending for ever when nothing is in flight.
    async fn answer(&mut self) -> Answer {
        match self {
            InFlight::None | InFlight::Sent { answer: None, .. } | InFlight::Running { answer: None, .. } => {
                std::future::pending().await
            }
            InFlight::Sent { answer: Some(answer), .. } => match answer.await {
                Ok(response) => Answer::Goal(response),
                Err(e) => Answer::Failed(format!("sending a move goal failed: {e:?}")),
            },
            InFlight::Running { goal, answer: Some(result) } => match result.await {
                Ok((GoalStatusEnum::Unknown, _)) => Answer::Failed(format!(
                    "the action server does not know the running goal {} (restarted without its checkpoint?)",
                    ros_goal_id(*goal).uuid
                )),
                Ok((_status, result)) => Answer::Result(result),
                Err(e) => Answer::Failed(format!("reading a move result failed: {e:?}")),
            },
        }
    }
}
