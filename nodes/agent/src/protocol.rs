//! The UAV controller node's protocol as a value (sans-IO, in the style of
//! quinn-proto): when to decide, the goal's phases (sent, accepted,
//! refused, ended), retries, and the first-turn order of lockstep.
//!
//! Inputs come in through `handle_*` with simulated time; goals to send
//! and telemetry to publish come out of [`ControllerProtocol::poll_output`];
//! [`ControllerProtocol::poll_timeout`] says at what simulated time a
//! retry is due. Nothing here sleeps, reads a clock or does I/O.
//!
//! The decisions are the agent's own ([`ControllerProtocol::new`]: a
//! [`Controller`] decides the moment its UAV needs a move and learns from
//! each result) or taken from outside ([`ControllerProtocol::external`]:
//! the need waits in [`ControllerProtocol::decision_request`] until
//! [`ControllerProtocol::handle_decision`] answers it, as the Python
//! environment does). Both go through the same phases.

use std::collections::VecDeque;

use perpetua_world::{moves_text, GoalId, Move, OtherUav, Severity, StateSpace, StateUpdate, UavState};
use serde::{Deserialize, Serialize};

use crate::controller::{Controller, Decision, Telemetry};

/// What the controller sends, publishes or logs.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerOutput {
    /// Send this move as the goal of the UAV's move action, under this id.
    /// A goal sent again (after a restart) has the id it had: the action
    /// server takes a known id as the goal it already has.
    SendGoal {
        /// The move.
        mv: Move,
        /// The goal's id.
        goal: GoalId,
    },
    /// The goal `goal` was accepted (or, after a restart, may be running):
    /// ask for its result.
    AwaitResult {
        /// The goal's id.
        goal: GoalId,
    },
    /// A decision's goal was accepted: publish its telemetry.
    Telemetry {
        /// Simulated time of the decision, s.
        t: f64,
        /// The decision.
        decision: Decision,
        /// The dense index of the state it was made in.
        state_index: u64,
        /// The agent's counters after it.
        telemetry: Box<Telemetry>,
    },
    /// Log this.
    Log {
        /// How severe.
        severity: Severity,
        /// What happened.
        message: String,
    },
}

/// How the controller takes its turns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerOptions {
    /// Decide first only once every lower-numbered UAV is moving and every
    /// UAV's state is known, as the in-process engine does.
    pub lockstep: bool,
    /// After a refused or lost goal, decide again this much later, simulated
    /// s (in lockstep at once: simulated time waits for the goal).
    pub retry_delay_s: f64,
    /// Makes this controller's goal ids its own: a node draws it once, at
    /// its first start, so that a controller started afresh does not reuse
    /// the ids of an earlier one that the server still remembers.
    pub goal_id_nonce: u64,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        Self { lockstep: false, retry_delay_s: 0.1, goal_id_nonce: 0 }
    }
}

/// What a decision is made from: the controller's view at the moment its
/// UAV needs its next move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRequest {
    /// Simulated time of the decision, s.
    pub t: f64,
    /// The UAV's state (docs/learning.md).
    pub state: UavState,
    /// Its dense index.
    pub state_index: u64,
    /// What the planner knows of every other UAV.
    pub others: Vec<OtherUav>,
}

/// A decision's telemetry as published.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Told {
    t: f64,
    decision: Decision,
    state_index: u64,
    telemetry: Box<Telemetry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum Phase {
    /// Waiting for this UAV's state (and, in lockstep, its turn) before
    /// the first decision.
    Start,
    /// Waiting for the decision from outside.
    Deciding(DecisionRequest),
    /// The goal of the move was sent; waiting for it to be accepted. The
    /// agent's own decision comes with it, for the telemetry.
    Sent { mv: Move, goal: GoalId, decision: Option<Decision>, state_index: u64, t: f64 },
    /// Accepted; waiting for its result.
    Running { goal: GoalId },
    /// Refused or lost: decide again at simulated time `at`.
    Retry { at: f64 },
}

/// A UAV controller's logic: its agent, what it knows of every UAV's
/// state, and where its goal is.
///
/// It serialises (serde) to what a restarted node needs to go on where it
/// was: a node writes it as its checkpoint whenever [`Self::revision`]
/// moves, and after reading one back calls [`Self::resume`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ControllerProtocol {
    uav: usize,
    /// The agent that decides, or none when decisions come from outside.
    controller: Option<Controller>,
    space: StateSpace,
    options: ControllerOptions,
    /// The latest state of every UAV, this one included.
    states: Vec<Option<StateUpdate>>,
    now: f64,
    phase: Phase,
    /// Goals sent, numbering their ids.
    goals_sent: u64,
    /// Moves on each change a restart must not lose.
    revision: u64,
    /// The running goal's decision as its telemetry told it, told again on
    /// resume: a node killed just after publishing it may have died before
    /// the sample left (readers count a decision once, by its number).
    #[serde(default)]
    told: Option<Told>,
    /// Restarted from a checkpoint: waiting for every UAV's state again
    /// before going on.
    #[serde(skip)]
    resuming: bool,
    /// Drained by the driver before it writes a checkpoint.
    #[serde(skip)]
    outputs: VecDeque<ControllerOutput>,
}

impl ControllerProtocol {
    /// A controller of `controller`'s UAV among `uavs`, before any state.
    pub fn new(controller: Controller, space: StateSpace, uavs: usize, options: ControllerOptions) -> Self {
        let uav = controller.uav();
        Self::with(uav, Some(controller), space, uavs, options)
    }

    /// A controller of `uav` among `uavs` whose decisions come from outside
    /// through [`Self::handle_decision`]; the outside learns from the
    /// rewards and states.
    pub fn external(uav: usize, space: StateSpace, uavs: usize, options: ControllerOptions) -> Self {
        Self::with(uav, None, space, uavs, options)
    }

    fn with(
        uav: usize,
        controller: Option<Controller>,
        space: StateSpace,
        uavs: usize,
        options: ControllerOptions,
    ) -> Self {
        Self {
            uav,
            controller,
            space,
            options,
            states: vec![None; uavs],
            now: 0.0,
            phase: Phase::Start,
            goals_sent: 0,
            revision: 0,
            told: None,
            resuming: false,
            outputs: VecDeque::new(),
        }
    }

    /// Counts the changes that a restarted node must find in its
    /// checkpoint: decisions, goals sent, answered or lost, results
    /// learned from. States and times are not among them: the graph's
    /// latched state topics give them again.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Goes on after a restart from a checkpoint, once every UAV's state
    /// has come again (the states kept may be older than the graph's, and
    /// the next decision is made from what the graph says now): a goal
    /// that was on its way is sent again (the server knows it by its id if
    /// it came), and the result of one that was running is asked for
    /// again.
    pub fn resume(&mut self) {
        self.states.iter_mut().for_each(|s| *s = None);
        self.resuming = true;
    }

    fn go_on(&mut self) {
        self.resuming = false;
        match self.phase {
            Phase::Sent { mv, goal, .. } => self.outputs.push_back(ControllerOutput::SendGoal { mv, goal }),
            Phase::Running { goal } => {
                self.tell();
                self.outputs.push_back(ControllerOutput::AwaitResult { goal });
            }
            Phase::Start | Phase::Deciding(_) | Phase::Retry { .. } => self.try_decide(),
        }
    }

    /// The agent, when it decides here (not from outside).
    pub fn controller(&self) -> Option<&Controller> {
        self.controller.as_ref()
    }

    /// This controller's UAV.
    pub fn uav(&self) -> usize {
        self.uav
    }

    /// The decision awaited from outside, if any.
    pub fn decision_request(&self) -> Option<&DecisionRequest> {
        match &self.phase {
            Phase::Deciding(request) => Some(request),
            _ => None,
        }
    }

    /// The moves the UAV may make from `waypoint`: the thesis's pruned
    /// action list (the moves that stay on the grid).
    pub fn legal_moves(&self, waypoint: perpetua_world::Cell) -> impl Iterator<Item = Move> + '_ {
        self.space.grid().pruned_moves(waypoint)
    }

    /// The decision from outside: `mv` is sent as the goal. Refused, with
    /// the legal moves named, when no decision is awaited or `mv` would
    /// leave the grid.
    pub fn handle_decision(&mut self, mv: Move) -> Result<(), String> {
        let Phase::Deciding(request) = &self.phase else {
            return Err(format!("uav_{} does not need a decision now", self.uav));
        };
        let from = request.state.waypoint;
        if !self.legal_moves(from).any(|m| m == mv) {
            return Err(format!(
                "uav_{}: {} ({}) leaves the grid from way-point ({} {} {}); legal moves there: {}",
                self.uav,
                mv.index(),
                mv.name(),
                from.ix,
                from.iy,
                from.iz,
                moves_text(self.legal_moves(from))
            ));
        }
        let (state_index, t) = (request.state_index, request.t);
        self.send(mv, None, state_index, t);
        Ok(())
    }

    /// Whether a goal has been sent and not yet answered.
    pub fn goal_in_flight(&self) -> bool {
        matches!(self.phase, Phase::Sent { .. })
    }

    /// Whether the goal was accepted and its result is awaited.
    pub fn awaiting_result(&self) -> bool {
        matches!(self.phase, Phase::Running { .. })
    }

    /// Whether [`Self::poll_output`] has something.
    #[inline]
    pub fn has_output(&self) -> bool {
        !self.outputs.is_empty()
    }

    /// What to send, publish or log next.
    #[inline]
    pub fn poll_output(&mut self) -> Option<ControllerOutput> {
        self.outputs.pop_front()
    }

    /// The simulated time at which a retry is due.
    #[inline]
    pub fn poll_timeout(&self) -> Option<f64> {
        match self.phase {
            Phase::Retry { at } => Some(at),
            _ => None,
        }
    }

    /// Simulated time has reached `t` (the clock, or a driver's timer).
    pub fn handle_timeout(&mut self, t: f64) {
        self.now = self.now.max(t);
        if !self.resuming {
            self.try_decide();
        }
    }

    /// A UAV's state (from its state topic).
    #[inline]
    pub fn handle_state(&mut self, update: StateUpdate) {
        if let Some(slot) = self.states.get_mut(update.uav) {
            *slot = Some(update);
            self.now = self.now.max(update.t);
            if self.resuming {
                if self.states.iter().all(Option::is_some) {
                    self.go_on();
                }
                return;
            }
            self.try_decide();
        }
    }

    /// The answer to the goal sent.
    pub fn handle_goal_response(&mut self, accepted: bool) {
        let Phase::Sent { decision, state_index, t, goal, .. } = self.phase else { return };
        self.revision += 1;
        if accepted {
            self.told = decision.zip(self.controller.as_ref()).map(|(decision, c)| Told {
                t,
                decision,
                state_index,
                telemetry: Box::new(*c.telemetry()),
            });
            self.tell();
            self.outputs.push_back(ControllerOutput::AwaitResult { goal });
            self.phase = Phase::Running { goal };
        } else {
            // The action server logged why; decide again a little later.
            self.abandon();
            self.phase = Phase::Retry { at: self.retry_at() };
            self.try_decide();
        }
    }

    /// The goal or its result was lost (`why`): decide again a little later.
    pub fn handle_goal_lost(&mut self, why: &str) {
        match self.phase {
            // The goal never ran: its draws are undone.
            Phase::Sent { .. } => self.abandon(),
            Phase::Running { .. } => {}
            Phase::Start | Phase::Deciding(_) | Phase::Retry { .. } => return,
        }
        self.revision += 1;
        self.outputs.push_back(ControllerOutput::Log {
            severity: Severity::Warn,
            message: format!("{why}; deciding again"),
        });
        self.phase = Phase::Retry { at: self.retry_at() };
        self.try_decide();
    }

    /// The result of the running goal: the reward credited during the move
    /// and the state reached at simulated time `t`. The controller learns
    /// and decides its next move at once.
    pub fn handle_result(&mut self, reward: u32, reached: UavState, t: f64) {
        if !self.awaiting_result() {
            return;
        }
        self.now = self.now.max(t);
        if let Some(c) = &mut self.controller {
            c.learn(reward, &reached);
        }
        self.decide(reached, t);
    }

    /// Publishes the running goal's telemetry, if its decision has one.
    fn tell(&mut self) {
        if let Some(Told { t, decision, state_index, telemetry }) = self.told.clone() {
            self.outputs.push_back(ControllerOutput::Telemetry { t, decision, state_index, telemetry });
        }
    }

    fn abandon(&mut self) {
        if let Some(c) = &mut self.controller {
            c.abandon();
        }
    }

    fn retry_at(&self) -> f64 {
        if self.options.lockstep {
            self.now
        } else {
            self.now + self.options.retry_delay_s
        }
    }

    #[inline]
    fn try_decide(&mut self) {
        // Most states come while the goal runs: nothing to decide.
        if let Phase::Running { .. } = self.phase {
            return;
        }
        self.try_decide_now();
    }

    fn try_decide_now(&mut self) {
        let ready = match self.phase {
            Phase::Start => !self.options.lockstep || self.my_first_turn(),
            Phase::Retry { at } => self.now + 1e-9 >= at,
            Phase::Deciding(_) | Phase::Sent { .. } | Phase::Running { .. } => false,
        };
        let Some(own) = self.states[self.uav()].filter(|s| ready && s.target.is_none()) else { return };
        let state = self.space.state(own.state_index);
        self.decide(state, own.t.max(self.now));
    }

    /// In lockstep the UAVs decide first in id order, each knowing the
    /// targets of those before it.
    fn my_first_turn(&self) -> bool {
        self.states.iter().all(Option::is_some)
            && self.states[..self.uav()].iter().all(|s| s.is_some_and(|s| s.target.is_some()))
    }

    fn decide(&mut self, state: UavState, t: f64) {
        let uav = self.uav();
        let others: Vec<OtherUav> = self
            .states
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != uav)
            .filter_map(|(j, s)| s.map(|s| OtherUav { uav: j, waypoint: s.waypoint, target: s.target }))
            .collect();
        let state_index = self.space.index(&state);
        match &mut self.controller {
            Some(c) => {
                let decision = c.decide(t, &state, &others);
                self.send(decision.mv, Some(decision), state_index, t);
            }
            None => {
                self.revision += 1;
                self.phase = Phase::Deciding(DecisionRequest { t, state, state_index, others });
            }
        }
    }

    fn send(&mut self, mv: Move, decision: Option<Decision>, state_index: u64, t: f64) {
        self.goals_sent += 1;
        let goal = goal_id(self.options.goal_id_nonce, self.uav, self.goals_sent);
        self.revision += 1;
        self.outputs.push_back(ControllerOutput::SendGoal { mv, goal });
        self.phase = Phase::Sent { mv, goal, decision, state_index, t };
    }
}

/// The id of goal number `n` of `uav`'s controller: a UUID of version 8
/// (custom, RFC 9562) made of the controller's nonce, its UAV and `n`, so
/// that a decision made again after a restart sends the goal it sent.
pub fn goal_id(nonce: u64, uav: usize, n: u64) -> GoalId {
    let mut id = [0u8; 16];
    // 48 bits of nonce, the version nibble, 12 bits of UAV; the variant
    // bits, then 62 bits of goal number.
    id[..6].copy_from_slice(&nonce.to_be_bytes()[2..]);
    let uav = (uav as u16) & 0x0fff;
    id[6..8].copy_from_slice(&(0x8000 | uav).to_be_bytes());
    id[8..].copy_from_slice(&n.to_be_bytes());
    id[8] = (id[8] & 0x3f) | 0x80;
    id
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{AgentParams, Algorithm};
    use perpetua_world::testing::thesis_world;
    use perpetua_world::{Cell, Direction, TimeReward};

    fn protocol(uav: usize, lockstep: bool) -> ControllerProtocol {
        let world = thesis_world();
        let space = StateSpace::new(&world.grid, 3).unwrap();
        let c = Controller::new(uav, Algorithm::QHtn, AgentParams::thesis(), &world, 5);
        ControllerProtocol::new(c, space, 2, ControllerOptions { lockstep, ..ControllerOptions::default() })
    }

    fn update(uav: usize, cell: Cell, t: f64, target: Option<Cell>) -> StateUpdate {
        let space = StateSpace::new(&thesis_world().grid, 3).unwrap();
        let state = UavState {
            waypoint: cell,
            time_rewards: vec![TimeReward::Available; 3],
            direction: Direction::None,
        };
        StateUpdate { uav, t, waypoint: cell, state_index: space.index(&state), target }
    }

    fn outputs(c: &mut ControllerProtocol) -> Vec<ControllerOutput> {
        std::iter::from_fn(|| c.poll_output()).collect()
    }

    #[test]
    fn in_lockstep_uav_1_decides_first_only_once_uav_0_is_moving() {
        let mut c = protocol(1, true);
        c.handle_state(update(1, Cell::new(1, 1, 1), 0.0, None));
        c.handle_state(update(0, Cell::new(0, 1, 0), 0.0, None));
        assert!(outputs(&mut c).is_empty(), "UAV 0 has not moved yet");
        c.handle_state(update(0, Cell::new(0, 1, 0), 0.0, Some(Cell::new(0, 0, 0))));
        assert!(matches!(outputs(&mut c)[..], [ControllerOutput::SendGoal { .. }]));
        assert!(c.goal_in_flight());
    }

    #[test]
    fn telemetry_comes_with_acceptance_and_a_refusal_leaves_no_trace() {
        let mut a = protocol(0, false);
        let mut b = protocol(0, false);
        for c in [&mut a, &mut b] {
            c.handle_state(update(0, Cell::new(0, 1, 0), 0.0, None));
            c.handle_state(update(1, Cell::new(1, 1, 1), 0.0, None));
        }
        let first = outputs(&mut a);
        assert!(matches!(first[..], [ControllerOutput::SendGoal { .. }]));
        // Refused: retried after the delay in simulated time, with the same draws.
        a.handle_goal_response(false);
        assert_eq!(a.poll_timeout(), Some(0.1));
        a.handle_timeout(0.05);
        assert!(outputs(&mut a).is_empty());
        a.handle_timeout(0.1);
        let retried = outputs(&mut a);
        let mv = |out: &[ControllerOutput]| match out {
            [ControllerOutput::SendGoal { mv, goal }] => (*mv, *goal),
            other => panic!("{other:?}"),
        };
        assert_eq!(mv(&retried).0, mv(&first).0, "the refused decision's draws are made again");
        assert_ne!(mv(&retried).1, mv(&first).1, "a goal of its own");
        assert_eq!(a.controller().unwrap().telemetry().decisions, 1);
        a.handle_goal_response(true);
        assert!(matches!(
            outputs(&mut a)[..],
            [ControllerOutput::Telemetry { .. }, ControllerOutput::AwaitResult { goal }] if goal == mv(&retried).1
        ));
        assert!(a.awaiting_result());
        // A result: learn and decide again at once.
        let reached = UavState {
            waypoint: Cell::new(0, 0, 0),
            time_rewards: vec![TimeReward::Available; 3],
            direction: Direction::None,
        };
        a.handle_result(1, reached, 2.2);
        assert!(matches!(outputs(&mut a)[..], [ControllerOutput::SendGoal { .. }]));
        assert_eq!(a.controller().unwrap().telemetry().rewards, 1);
        // The controller that was never refused made the same first decision.
        assert_eq!(mv(&outputs(&mut b)), mv(&first));
    }

    /// A controller written out as a checkpoint and read back, as a node
    /// restarted at that moment does.
    fn restarted(c: &ControllerProtocol) -> ControllerProtocol {
        let mut c: ControllerProtocol = serde_json::from_str(&serde_json::to_string(c).unwrap()).unwrap();
        c.resume();
        c
    }

    #[test]
    fn a_controller_restarted_from_its_checkpoint_goes_on_as_if_never_stopped() {
        let reached = |cell: Cell| UavState {
            waypoint: cell,
            time_rewards: vec![TimeReward::Available; 3],
            direction: Direction::None,
        };
        let mut a = protocol(0, true);
        a.handle_state(update(0, Cell::new(0, 1, 0), 0.0, None));
        a.handle_state(update(1, Cell::new(1, 1, 1), 0.0, None));
        let first = outputs(&mut a);
        let ControllerOutput::SendGoal { goal: first_goal, .. } = first[0] else { panic!("{first:?}") };
        // Stopped with the goal on its way: sent again under its id once
        // every UAV's state has come again.
        let mut b = restarted(&a);
        assert!(outputs(&mut b).is_empty());
        b.handle_state(update(0, Cell::new(0, 1, 0), 0.0, None));
        assert!(outputs(&mut b).is_empty(), "UAV 1's state has not come yet");
        b.handle_state(update(1, Cell::new(1, 1, 1), 0.0, None));
        assert_eq!(outputs(&mut b), first);
        // Accepted, then stopped while the move runs: the result is asked
        // for again.
        let mut accepted = Vec::new();
        for c in [&mut a, &mut b] {
            c.handle_goal_response(true);
            let out = outputs(c);
            assert!(
                matches!(out[..], [ControllerOutput::Telemetry { .. }, ControllerOutput::AwaitResult { goal }] if goal == first_goal)
            );
            accepted = out;
        }
        let mut c = restarted(&b);
        c.handle_state(update(0, Cell::new(0, 1, 0), 0.0, Some(Cell::new(0, 0, 0))));
        c.handle_state(update(1, Cell::new(1, 1, 1), 0.0, None));
        // Its decision's telemetry again, then the result asked for: the node
        // may have died before that sample left.
        assert_eq!(outputs(&mut c), accepted);
        // The same learning and the same next decision, draws included.
        for p in [&mut a, &mut c] {
            p.handle_result(1, reached(Cell::new(0, 0, 0)), 2.2);
        }
        let (next_a, next_c) = (outputs(&mut a), outputs(&mut c));
        assert!(matches!(next_a[..], [ControllerOutput::SendGoal { goal, .. }] if goal != first_goal));
        assert_eq!(next_a, next_c);
        assert_eq!(a.controller(), c.controller(), "Q-table, state dictionary, random stream and counters");
        assert_eq!(a.revision(), c.revision());
    }

    #[test]
    fn a_lost_goal_is_decided_again() {
        let mut c = protocol(0, true);
        c.handle_state(update(0, Cell::new(0, 1, 0), 0.0, None));
        c.handle_state(update(1, Cell::new(1, 1, 1), 0.0, None));
        outputs(&mut c);
        c.handle_goal_lost("no answer");
        let out = outputs(&mut c);
        assert!(matches!(&out[0], ControllerOutput::Log { message, .. } if message.contains("no answer")));
        // In lockstep at once: simulated time waits for the goal.
        assert!(matches!(out[1], ControllerOutput::SendGoal { .. }));
    }
}
