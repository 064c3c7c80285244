//! The action server node's protocol as a value (sans-IO, in the style of
//! quinn-proto): tick assembly from the UAVs' poses, the laws, the goal
//! table of each UAV's move action (goal, feedback, result, cancel by id,
//! by time or all), the bubble services, when each latched topic is due,
//! and the lockstep acknowledgements.
//!
//! Inputs come in through `handle_*`, stamped with the simulated time of
//! the poses; what to publish, send or answer comes out of
//! [`ActionServerProtocol::poll_output`] (drain it after every `handle_*`
//! call), with the messages' contents read from the accessors. Requests
//! that are answered at once (a goal, a cancel, a service call) are
//! answered by the `handle_*` call's return value. Every timeout is in
//! simulated time; nothing here sleeps, reads a clock or does I/O.

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::action_server::{ActionServer, MoveEnd, MoveGoal, MoveResult};
use crate::config::{MoveParams, WorldConfig};
use crate::grid::{Cell, Move};
use crate::laws::Pop;
use crate::state::{Direction, StateSpace, UavState};

/// A goal's id: the UUID of ROS 2's action protocol.
pub type GoalId = [u8; 16];

/// A goal's status, with the values of action_msgs/msg/GoalStatus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[repr(i8)]
pub enum GoalStatus {
    /// Not a goal this server knows.
    Unknown = 0,
    /// Accepted, not executing yet (not used: goals execute at once).
    Accepted = 1,
    /// Executing.
    Executing = 2,
    /// Being canceled (not used: a cancel ends the goal at once).
    Canceling = 3,
    /// Reached its way-point.
    Succeeded = 4,
    /// Canceled by a client.
    Canceled = 5,
    /// Ended without reaching its way-point (timed out).
    Aborted = 6,
}

/// Log severity of a message the protocol asks its node to log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Severity {
    /// Information.
    Info,
    /// Something went wrong, the node goes on.
    Warn,
}

/// How a goal ended: the move's result and where and when it ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalResult {
    /// The move's result (reward, state reached, message).
    pub result: MoveResult,
    /// Simulated time of the end, s.
    pub t: f64,
    /// The UAV's measured position then.
    pub position: Point3<f64>,
}

/// One goal of a UAV's move action.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalRecord {
    /// Its id.
    pub id: GoalId,
    /// When it was accepted, simulated ns.
    pub accepted_ns: i64,
    /// Its status.
    pub status: GoalStatus,
    /// Its result, once it ended.
    pub result: Option<GoalResult>,
}

/// The answer to a goal request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GoalVerdict {
    /// Whether the goal was accepted (the reason of a refusal is logged).
    pub accepted: bool,
    /// The time of the answer, simulated ns.
    pub stamp_ns: i64,
}

/// The answer to a result request.
#[derive(Debug, Clone, PartialEq)]
pub enum ResultAnswer<'a> {
    /// The goal is executing: its result comes with [`ServerOutput::GoalEnded`].
    Pending,
    /// The goal ended.
    Ended(&'a GoalRecord),
    /// No such goal.
    Unknown,
}

/// What a cancel request names, as the ROS 2 action protocol reads it: a
/// goal id (none: every goal) and a time (none: whenever accepted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CancelTarget {
    /// The goal named, if any.
    pub goal_id: Option<GoalId>,
    /// Goals accepted at or before this simulated time (ns), if given.
    pub accepted_up_to_ns: Option<i64>,
}

impl CancelTarget {
    /// From the request's fields: an all-zero id and a zero time name nothing.
    pub fn from_request(goal_id: GoalId, stamp_ns: i64) -> Self {
        Self {
            goal_id: Some(goal_id).filter(|id| *id != [0; 16]),
            accepted_up_to_ns: Some(stamp_ns).filter(|&t| t != 0),
        }
    }

    /// Whether the request cancels goal `id` accepted at `accepted_ns`:
    /// neither named cancels all; an id cancels that goal; a time cancels
    /// the goals accepted at or before it; both, either.
    pub fn cancels(&self, id: GoalId, accepted_ns: i64) -> bool {
        match (self.goal_id, self.accepted_up_to_ns) {
            (None, None) => true,
            (named, up_to) => named == Some(id) || up_to.is_some_and(|t| accepted_ns <= t),
        }
    }
}

/// The return code of a cancel, as action_msgs/srv/CancelGoal has it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CancelCode {
    /// The goals listed are canceling.
    None,
    /// Nothing to cancel.
    Rejected,
    /// The goal named was never seen.
    UnknownGoal,
    /// The goal named has already ended.
    GoalTerminated,
}

/// The answer to a cancel request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CancelAnswer {
    /// The return code.
    pub code: CancelCode,
    /// The goals canceled: id and acceptance time (ns).
    pub canceling: Vec<(GoalId, i64)>,
}

/// A UAV's state as its state topic carries it, and as a controller needs
/// it: the way-point, the 7-field state's dense index and the move target.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StateUpdate {
    /// The UAV.
    pub uav: usize,
    /// Simulated time, s.
    pub t: f64,
    /// Its way-point.
    pub waypoint: Cell,
    /// The dense index of its state.
    pub state_index: u64,
    /// Its move target, while a move executes.
    pub target: Option<Cell>,
}

/// What the action server publishes, sends or logs.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerOutput {
    /// Send a UAV's new position setpoint (to the physics).
    Setpoint {
        /// The UAV.
        uav: usize,
        /// Where to fly.
        position: Point3<f64>,
    },
    /// A UAV's state is due (it changed, or the state period passed):
    /// [`ActionServerProtocol::state_update`] and
    /// [`ActionServerProtocol::state_report`] give what was published.
    State {
        /// The UAV.
        uav: usize,
    },
    /// A reward event: a bubble popped by a UAV.
    Reward {
        /// The pop.
        pop: Pop,
        /// The UAV's pops so far, this one included.
        total: u32,
        /// Simulated time of the pop, s.
        t: f64,
    },
    /// The bubbles are due (they changed, or a second passed).
    Bubbles,
    /// The markers are due (every 0.1 s).
    Markers,
    /// Feedback on a running goal: [`ActionServer::feedback`] gives it.
    Feedback {
        /// The UAV.
        uav: usize,
        /// The goal.
        goal: GoalId,
    },
    /// A goal ended: answer its waiting result requests with
    /// [`ActionServerProtocol::goal`].
    GoalEnded {
        /// The UAV.
        uav: usize,
        /// The goal.
        goal: GoalId,
    },
    /// A UAV's goal statuses changed: [`ActionServerProtocol::goal_statuses`].
    Statuses {
        /// The UAV.
        uav: usize,
    },
    /// Lockstep: acknowledge the tick at simulated time `t`.
    TickAck {
        /// The tick's time, s.
        t: f64,
    },
    /// Log this.
    Log {
        /// How severe.
        severity: Severity,
        /// What happened.
        message: String,
    },
}

/// The publication periods and the lockstep switch.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ServerOptions {
    /// Publish each UAV's state at least this often, simulated s.
    pub state_period_s: f64,
    /// Acknowledge each tick once the laws ran and every UAV whose move
    /// ended has its next goal (UAV 1's result released only after UAV 0
    /// has its next goal).
    pub lockstep: bool,
    /// Publish what only late or lossy subscribers and viewers need: each
    /// state again after `state_period_s` (with its goal's feedback), the
    /// bubbles every second, the markers (every 0.1 s). Off, the outputs
    /// are the changes alone: the in-process bus with nobody recording
    /// loses nothing, has no late joiner and shows nothing.
    #[serde(default = "republish_default")]
    pub republish: bool,
}

fn republish_default() -> bool {
    true
}

/// The default of the action server's `state_period_s`, simulated s.
pub const STATE_PERIOD_S: f64 = 0.1;

impl Default for ServerOptions {
    fn default() -> Self {
        Self { state_period_s: STATE_PERIOD_S, lockstep: false, republish: true }
    }
}

/// How many ended goals each UAV remembers for late result requests.
const ENDED_GOALS_KEPT: usize = 16;

/// A UAV's state as last published, with its collision count: all but the
/// time is compared to decide whether the state changed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct PublishedState {
    update: StateUpdate,
    collisions: u32,
}

impl PublishedState {
    fn same_fields(&self, other: &PublishedState) -> bool {
        self.update.state_index == other.update.state_index
            && self.update.target == other.update.target
            && self.collisions == other.collisions
    }
}

/// The action server's logic.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ActionServerProtocol {
    core: ActionServer,
    space: StateSpace,
    options: ServerOptions,
    /// The latest pose of each UAV: (stamp, position).
    latest: Vec<Option<(f64, Point3<f64>)>>,
    /// Each UAV's poses of ticks not yet assembled, oldest first: several
    /// ticks can be on their way at once, and the UAVs' topics interleave.
    arriving: Vec<VecDeque<(f64, Point3<f64>)>>,
    /// The positions of the current tick.
    positions: Vec<Point3<f64>>,
    /// The way-points of the current tick.
    cells: Vec<Cell>,
    /// Where each of `cells` is ([`crate::grid::Grid::cell_centre`]); filled at the
    /// first tick, and after a restart.
    #[serde(skip)]
    centres: Vec<Point3<f64>>,
    /// The direction field of each UAV's state at the current tick.
    directions: Vec<Direction>,
    /// The current tick's time; below 0 before the first.
    now: f64,
    /// Each UAV's executing goal.
    goals: Vec<Option<GoalRecord>>,
    /// Each UAV's last ended goals.
    ended: Vec<VecDeque<GoalRecord>>,
    /// Where the scan of the current tick's ended moves goes on.
    scan_from: Option<usize>,
    /// Lockstep: the tick waiting for its acknowledgement.
    pending_ack: Option<f64>,
    /// Lockstep: the last tick acknowledged.
    acked: Option<f64>,
    /// Each UAV's state as last published.
    published: Vec<Option<PublishedState>>,
    /// The revision and the time code the states were last compared at.
    /// While both stay and no way-point changes, no state field can change,
    /// so only the state period is checked (most ticks). Not kept: a
    /// resumed server compares.
    #[serde(skip)]
    compared: Option<(u64, u64)>,
    /// Before this simulated time, and at the revision of `compared`, the
    /// time code is the one compared ([`crate::laws::World::time_rewards_hold_until`]).
    #[serde(skip)]
    time_code_until: f64,
    /// Whether a UAV's way-point changed since the states were compared.
    #[serde(skip)]
    cells_changed: bool,
    next_bubbles: f64,
    next_markers: f64,
    bubbles_dirty: bool,
    /// Each UAV's last pop (pop, total, time), published again on resume.
    last_rewards: Vec<Option<(Pop, u32, f64)>>,
    /// Moves on each change a restart must not lose.
    revision: u64,
    /// Drained by the driver before it writes a checkpoint.
    #[serde(skip)]
    outputs: VecDeque<ServerOutput>,
}

impl ActionServerProtocol {
    /// A fresh world for `uavs` UAVs, before the first tick.
    pub fn new(config: &WorldConfig, moves: MoveParams, uavs: usize, options: ServerOptions) -> Self {
        Self {
            core: ActionServer::new(config, moves, uavs),
            space: StateSpace::new(&config.grid, config.bubbles.len())
                .expect("state space checked by the config loader"),
            options,
            latest: vec![None; uavs],
            arriving: vec![VecDeque::new(); uavs],
            positions: vec![Point3::origin(); uavs],
            cells: vec![Cell::new(-1, -1, -1); uavs],
            centres: Vec::new(),
            directions: vec![Direction::None; uavs],
            now: -1.0,
            goals: vec![None; uavs],
            ended: vec![VecDeque::new(); uavs],
            scan_from: None,
            pending_ack: None,
            acked: None,
            published: vec![None; uavs],
            compared: None,
            cells_changed: false,
            time_code_until: f64::NEG_INFINITY,
            next_bubbles: 0.0,
            next_markers: 0.0,
            bubbles_dirty: true,
            last_rewards: vec![None; uavs],
            revision: 0,
            outputs: VecDeque::new(),
        }
    }

    /// Switches [`ServerOptions::republish`].
    pub fn set_republish(&mut self, on: bool) {
        self.options.republish = on;
    }

    /// Counts the changes a restarted node must find in its checkpoint:
    /// goals accepted and ended, pops, relapses, contacts, models added
    /// and deleted. Between them the server's state follows from the
    /// simulated time and the poses, which the physics gives again.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Goes on after a restart from a checkpoint: the poses of ticks on
    /// their way are dropped (the physics publishes on, and sends an
    /// unacknowledged tick again), and what the graph's latched topics
    /// held is published again: each UAV's state, goal statuses and its
    /// running move's setpoint, the bubbles, and each UAV's last pop (a
    /// reader counts it once, by its total).
    pub fn resume(&mut self) {
        self.latest.iter_mut().for_each(|l| *l = None);
        self.arriving.iter_mut().for_each(VecDeque::clear);
        self.published.iter_mut().for_each(|p| *p = None);
        self.bubbles_dirty = true;
        let grid = self.core.world().config().grid.clone();
        for uav in 0..self.uav_count() {
            if let Some(m) = self.core.active_move(uav) {
                self.outputs.push_back(ServerOutput::Setpoint { uav, position: grid.position(m.target) });
            }
            self.outputs.push_back(ServerOutput::Statuses { uav });
            if let Some((pop, total, t)) = self.last_rewards[uav] {
                self.outputs.push_back(ServerOutput::Reward { pop, total, t });
            }
        }
        self.advance();
    }

    /// The laws, moves and credits.
    #[inline]
    pub fn core(&self) -> &ActionServer {
        &self.core
    }

    /// The numbering of states.
    pub fn space(&self) -> &StateSpace {
        &self.space
    }

    /// The current tick's simulated time (below 0 before the first).
    pub fn now(&self) -> f64 {
        self.now
    }

    /// The current tick's positions.
    pub fn positions(&self) -> &[Point3<f64>] {
        &self.positions
    }

    /// Number of UAVs.
    pub fn uav_count(&self) -> usize {
        self.goals.len()
    }

    /// Lockstep: the tick waiting for the next goals before it is
    /// acknowledged, and the first UAV still owing its goal.
    pub fn waiting_for_goals(&self) -> Option<(f64, usize)> {
        let t = self.pending_ack?;
        let uav = match self.scan_from {
            Some(from) => from - 1,
            None => (0..self.uav_count()).find(|&u| self.core.active_move(u).is_none())?,
        };
        Some((t, uav))
    }

    /// UAV `uav`'s state as last published ([`ServerOutput::State`]), as a
    /// controller needs it; `None` before the first.
    #[inline]
    pub fn state_update(&self, uav: usize) -> Option<StateUpdate> {
        self.published[uav].map(|p| p.update)
    }

    /// UAV `uav`'s whole state as last published, for its state message:
    /// the 7 fields, the measured position and the collisions it took part
    /// in. Read it when its [`ServerOutput::State`] comes out.
    pub fn state_report(&self, uav: usize) -> Option<(StateUpdate, UavState, Point3<f64>, u32)> {
        let p = self.published[uav]?;
        Some((p.update, self.space.state(p.update.state_index), self.positions[uav], p.collisions))
    }

    /// A goal of `uav`, executing or among the last ended.
    pub fn goal(&self, uav: usize, id: GoalId) -> Option<&GoalRecord> {
        self.goals[uav].iter().chain(&self.ended[uav]).find(|g| g.id == id)
    }

    /// `uav`'s executing goal and its last ended ones (the status topic).
    pub fn goal_statuses(&self, uav: usize) -> impl Iterator<Item = &GoalRecord> {
        self.goals[uav].iter().chain(&self.ended[uav])
    }

    /// What to publish, send or log next.
    #[inline]
    pub fn poll_output(&mut self) -> Option<ServerOutput> {
        self.outputs.pop_front()
    }

    /// UAV `uav`'s pose at simulated time `t`. A tick is complete when
    /// every UAV has reported the same time; then the laws run at it.
    pub fn handle_pose(&mut self, uav: usize, t: f64, position: Point3<f64>) -> Result<(), String> {
        let count = self.uav_count();
        if uav >= count {
            return Err(format!("there is no UAV {uav}; UAV ids are 0 to {}", count - 1));
        }
        if !t.is_finite() || !position.iter().all(|v| v.is_finite()) {
            return Err(format!("pose {position:?} at t = {t} is not finite"));
        }
        if t > self.now {
            let queue = &mut self.arriving[uav];
            if queue.back().is_none_or(|&(last, _)| t > last) {
                if queue.len() >= ARRIVING_KEPT {
                    queue.pop_front();
                }
                queue.push_back((t, position));
            }
            self.assemble();
            return Ok(());
        }
        self.latest[uav] = Some((t, position));
        let complete = self.latest.iter().all(|l| l.is_some_and(|(lt, _)| lt == t));
        if complete && self.acked.is_some_and(|a| t <= a) {
            // The physics published an acknowledged tick again (it missed
            // the acknowledgement), or one before it (it restarted from its
            // checkpoint and catches up): acknowledged again, passed over.
            self.latest.iter_mut().for_each(|l| *l = None);
            self.outputs.push_back(ServerOutput::TickAck { t });
        }
        Ok(())
    }

    /// Every UAV's pose of the tick at `t` at once, `positions` by UAV id,
    /// as the in-process engine has them: the same as [`Self::handle_pose`]
    /// for each UAV in id order, without the assembly queues when no
    /// earlier tick is still being assembled.
    #[inline]
    pub fn handle_tick(&mut self, t: f64, positions: &[Point3<f64>]) -> Result<(), String> {
        // A finite sum has finite terms; a sum that overflows goes the
        // careful way, which decides the same.
        let sum: f64 = positions.iter().map(|p| p.x + p.y + p.z).sum();
        let direct = positions.len() == self.uav_count()
            && t > self.now
            && (t + sum).is_finite()
            && self.arriving.iter().all(VecDeque::is_empty);
        if !direct {
            return positions.iter().enumerate().try_for_each(|(uav, p)| self.handle_pose(uav, t, *p));
        }
        for ((latest, position), p) in self.latest.iter_mut().zip(&mut self.positions).zip(positions) {
            *latest = Some((t, *p));
            *position = *p;
        }
        self.tick(t);
        Ok(())
    }

    /// Runs every tick whose poses have all arrived, in order. A tick that
    /// some UAV has a later pose for, but not this one, can never complete
    /// (its pose was lost): it is passed over.
    fn assemble(&mut self) {
        loop {
            let mut oldest = f64::INFINITY;
            let mut newest = f64::NEG_INFINITY;
            for queue in &self.arriving {
                let Some(&(t, _)) = queue.front() else { return };
                oldest = oldest.min(t);
                newest = newest.max(t);
            }
            if oldest == newest {
                let assembled = self.latest.iter_mut().zip(&mut self.positions).zip(&mut self.arriving);
                for ((latest, position), queue) in assembled {
                    *latest = queue.pop_front();
                    *position = latest.expect("every queue had a pose").1;
                }
                self.tick(oldest);
            } else {
                for queue in &mut self.arriving {
                    if queue.front().is_some_and(|&(t, _)| t < newest) {
                        queue.pop_front();
                    }
                }
            }
        }
    }

    /// Runs the tick at `t`, whose poses are in `positions` (and `latest`).
    fn tick(&mut self, t: f64) {
        self.now = t;
        let grid = &self.core.world().config().grid;
        if self.centres.len() != self.cells.len() {
            self.centres = self.cells.iter().map(|&c| grid.cell_centre(c)).collect();
        }
        let mut moved_cell = false;
        for ((p, c), centre) in self.positions.iter().zip(&mut self.cells).zip(&mut self.centres) {
            let cell = grid.nearest_cell_near(p, *c, centre);
            if cell != *c {
                moved_cell = true;
                *c = cell;
                *centre = grid.cell_centre(cell);
            }
        }
        // With two UAVs the direction depends on the way-points alone; with
        // more, on the distances too.
        self.cells_changed |= moved_cell;
        if moved_cell || self.uav_count() > 2 {
            for uav in 0..self.uav_count() {
                self.directions[uav] = self.core.direction(uav, &self.positions, &self.cells);
            }
        }
        let laws = self.core.apply_laws(t, &self.positions);
        if !laws.pops.is_empty() {
            // Each pop's total counts this tick's pops up to it.
            let mut running = self.core.pops().to_vec();
            for pop in &laws.pops {
                running[pop.uav] -= 1;
            }
            for pop in &laws.pops {
                running[pop.uav] += 1;
                let reward = (*pop, running[pop.uav], t);
                self.last_rewards[pop.uav] = Some(reward);
                self.outputs.push_back(ServerOutput::Reward { pop: reward.0, total: reward.1, t });
            }
        }
        if !laws.pops.is_empty() || !laws.relapses.is_empty() || laws.collisions > 0 || laws.contacts_changed
        {
            self.revision += 1;
        }
        self.bubbles_dirty |= !laws.pops.is_empty() || !laws.relapses.is_empty();
        self.scan_from = Some(0);
        // Tick 0 is acknowledged in any pacing, once every UAV has its first
        // goal: a real-time physics may start its clock on it
        // (`PhysicsProtocol::set_start_on_acknowledgement`).
        if self.options.lockstep || t == 0.0 {
            self.pending_ack = Some(t);
        }
        self.advance();
    }

    /// Finishes the moves that end at this tick, in UAV order; acknowledges
    /// the tick when it may; publishes what is due. In lockstep the scan
    /// pauses after each ended move until that UAV has its next goal, as
    /// the in-process order of docs/world.md has it: UAV 1 decides knowing
    /// UAV 0's new target, UAV 0 while UAV 1 still flies.
    fn advance(&mut self) {
        self.publish_due();
        if let Some(from) = self.scan_from {
            let resume = from == 0 || !self.options.lockstep || self.core.active_move(from - 1).is_some();
            if resume {
                self.scan_from = None;
                let n = self.uav_count();
                for uav in from..n {
                    if let Some(result) = self.core.finish_move(uav, self.now, &self.positions) {
                        let status = result.end.status();
                        if !result.success() {
                            self.log(Severity::Warn, format!("UAV {uav}: {}", result.message()));
                        }
                        self.end_goal(uav, status, result);
                        if self.options.lockstep && uav + 1 < n {
                            self.scan_from = Some(uav + 1);
                            break;
                        }
                    }
                }
            }
        }
        if let Some(t) = self.pending_ack.filter(|_| self.scan_from.is_none()) {
            if (0..self.uav_count()).all(|u| self.core.active_move(u).is_some()) {
                self.outputs.push_back(ServerOutput::TickAck { t });
                self.pending_ack = None;
                self.acked = Some(t);
            }
        }
    }

    fn end_goal(&mut self, uav: usize, status: GoalStatus, result: MoveResult) {
        // The move ended: a change, with or without its goal's record.
        self.revision += 1;
        let Some(mut g) = self.goals[uav].take() else { return };
        g.status = status;
        g.result = Some(GoalResult { result, t: self.now, position: self.positions[uav] });
        let id = g.id;
        if self.ended[uav].len() >= ENDED_GOALS_KEPT {
            self.ended[uav].pop_front();
        }
        self.ended[uav].push_back(g);
        self.outputs.push_back(ServerOutput::GoalEnded { uav, goal: id });
        self.outputs.push_back(ServerOutput::Statuses { uav });
    }

    /// A goal for `uav`'s move action: `goal` is the request as read (or why
    /// it could not be). Accepted goals start at once.
    ///
    /// A goal whose id the server already has (executing or ended) is that
    /// goal, sent again by a client that restarted not knowing whether it
    /// came: accepted again, with the stamp of its first acceptance, and
    /// nothing else happens.
    pub fn handle_goal(&mut self, uav: usize, id: GoalId, goal: Result<MoveGoal, String>) -> GoalVerdict {
        if let Some(known) = (uav < self.uav_count()).then(|| self.goal(uav, id)).flatten() {
            return GoalVerdict { accepted: true, stamp_ns: known.accepted_ns };
        }
        let stamp_ns = ns(self.now.max(0.0));
        let verdict = if uav >= self.uav_count() {
            Err(format!("there is no UAV {uav}"))
        } else if self.now < 0.0 {
            Err("no pose received yet from the physics node".to_owned())
        } else {
            goal.and_then(|g| {
                self.core.start_move(uav, g, self.now, &self.positions).map_err(|e| e.to_string())
            })
        };
        let accepted = match verdict {
            Ok(position) => {
                self.revision += 1;
                self.outputs.push_back(ServerOutput::Setpoint { uav, position });
                self.goals[uav] = Some(GoalRecord {
                    id,
                    accepted_ns: stamp_ns,
                    status: GoalStatus::Executing,
                    result: None,
                });
                self.outputs.push_back(ServerOutput::Statuses { uav });
                self.advance();
                true
            }
            Err(reason) => {
                self.log(Severity::Warn, format!("rejected a move goal for UAV {uav}: {reason}"));
                false
            }
        };
        GoalVerdict { accepted, stamp_ns }
    }

    /// A request for the result of `uav`'s goal `id`.
    pub fn handle_result_request(&self, uav: usize, id: GoalId) -> ResultAnswer<'_> {
        match self.goal(uav, id) {
            Some(g) if g.result.is_none() => ResultAnswer::Pending,
            Some(g) => ResultAnswer::Ended(g),
            None => ResultAnswer::Unknown,
        }
    }

    /// A cancel request for `uav`'s goals, answered as rcl answers it.
    pub fn handle_cancel(&mut self, uav: usize, target: CancelTarget) -> CancelAnswer {
        // One goal at a time per UAV: the executing one, if the request names it.
        let named = self.goals[uav]
            .as_ref()
            .filter(|g| target.cancels(g.id, g.accepted_ns))
            .map(|g| (g.id, g.accepted_ns));
        if let Some(goal) = named {
            if let Some((result, hold)) = self.core.cancel_move(uav, self.now, &self.positions) {
                self.outputs.push_back(ServerOutput::Setpoint { uav, position: hold });
                self.end_goal(uav, GoalStatus::Canceled, result);
                self.advance();
                return CancelAnswer { code: CancelCode::None, canceling: vec![goal] };
            }
        }
        let code = match target.goal_id {
            Some(id) if self.ended[uav].iter().any(|g| g.id == id) => CancelCode::GoalTerminated,
            Some(_) => CancelCode::UnknownGoal,
            None => CancelCode::Rejected,
        };
        CancelAnswer { code, canceling: Vec::new() }
    }

    /// `/delete_model`: pops a bubble without reward.
    pub fn handle_delete_model(&mut self, name: &str) -> Result<String, String> {
        let t = self.now.max(0.0);
        self.core.world_mut().delete_model(name, t)?;
        self.revision += 1;
        self.bubbles_dirty = true;
        self.advance();
        Ok(format!("deleted '{name}'"))
    }

    /// `/add_model`: restores a popped bubble at its registered place.
    pub fn handle_add_model(&mut self, name: &str, position: Option<[f64; 3]>) -> Result<String, String> {
        self.core.world_mut().add_model(name, position)?;
        self.revision += 1;
        self.bubbles_dirty = true;
        self.advance();
        Ok(format!("added '{name}'"))
    }

    fn log(&mut self, severity: Severity, message: String) {
        self.outputs.push_back(ServerOutput::Log { severity, message });
    }

    /// Each UAV's state when it changed (all but the measured position) or
    /// `state_period_s` after the last, with feedback on its running goal;
    /// the bubbles when they changed and every second; the markers every
    /// 0.1 s; all in simulated time.
    fn publish_due(&mut self) {
        let t = self.now;
        if t < 0.0 {
            return;
        }
        let world = self.core.world();
        // The time code changes with the revision, or when a recent pop
        // stops being recent: on most ticks neither.
        let time_code = match self.compared {
            Some((revision, code)) if revision == self.revision && t < self.time_code_until => code,
            _ => {
                self.time_code_until = world.time_rewards_hold_until(t);
                StateSpace::time_code((0..world.bubbles().len()).map(|i| world.time_reward(i, t)))
            }
        };
        // Every field of a state follows from the way-points, the time code,
        // the directions (from the way-points alone with two UAVs), the
        // targets and the collisions. A target changes only when a goal
        // starts or ends, and a collision is counted, each moving the
        // revision.
        let may_have_changed =
            self.compared != Some((self.revision, time_code)) || self.cells_changed || self.uav_count() > 2;
        self.compared = Some((self.revision, time_code));
        self.cells_changed = false;
        let period = self.options.state_period_s;
        for uav in 0..self.uav_count() {
            let period_over = self.published[uav]
                .as_ref()
                .is_none_or(|last| self.options.republish && t - last.update.t + 1e-9 >= period);
            if !period_over && !may_have_changed {
                continue;
            }
            let now = PublishedState {
                update: StateUpdate {
                    uav,
                    t,
                    waypoint: self.cells[uav],
                    state_index: self.space.index_of_code(self.cells[uav], time_code, self.directions[uav]),
                    target: self.core.active_move(uav).map(|m| m.target),
                },
                collisions: world.uav_collisions()[uav],
            };
            if !period_over && self.published[uav].as_ref().is_some_and(|last| last.same_fields(&now)) {
                continue;
            }
            self.published[uav] = Some(now);
            self.outputs.push_back(ServerOutput::State { uav });
            if let Some(g) = &self.goals[uav] {
                self.outputs.push_back(ServerOutput::Feedback { uav, goal: g.id });
            }
        }
        let periodic = self.options.republish && t + 1e-9 >= self.next_bubbles;
        if periodic {
            self.next_bubbles = t + 1.0;
        }
        if periodic || self.bubbles_dirty {
            self.bubbles_dirty = false;
            self.outputs.push_back(ServerOutput::Bubbles);
        }
        if self.options.republish && t + 1e-9 >= self.next_markers {
            self.next_markers = t + 0.1;
            self.outputs.push_back(ServerOutput::Markers);
        }
    }
}

/// A move goal as the action's goal message gives it: a move's name, or
/// (an empty name) a target way-point.
pub fn move_goal(grid: &crate::grid::Grid, name: &str, target: Point3<f64>) -> Result<MoveGoal, String> {
    if name.is_empty() {
        if !target.iter().all(|v| v.is_finite()) {
            return Err(format!("target {target:?} is not finite"));
        }
        grid.cell_at(&target)
            .map(MoveGoal::Waypoint)
            .ok_or_else(|| format!("target {target:?} is not a way-point of the grid"))
    } else {
        Move::from_name(name).map(MoveGoal::Step).ok_or_else(|| {
            format!(
                "unknown move '{name}'; allowed: move_left, move_right, move_backward, move_forward, move_down, \
                 move_up, or an empty move with a target way-point"
            )
        })
    }
}

/// How many unassembled ticks of poses are kept per UAV.
const ARRIVING_KEPT: usize = 64;

/// Simulated seconds as ns.
pub fn ns(t: f64) -> i64 {
    (t * 1e9).round() as i64
}

impl MoveEnd {
    /// The goal status a move's end gives.
    pub fn status(self) -> GoalStatus {
        match self {
            MoveEnd::Reached => GoalStatus::Succeeded,
            MoveEnd::TimedOut => GoalStatus::Aborted,
            MoveEnd::Canceled => GoalStatus::Canceled,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{thesis_moves, thesis_world};

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    fn server(uavs: usize, lockstep: bool) -> ActionServerProtocol {
        let options = ServerOptions { lockstep, ..ServerOptions::default() };
        ActionServerProtocol::new(&thesis_world(), thesis_moves(), uavs, options)
    }

    fn outputs(s: &mut ActionServerProtocol) -> Vec<ServerOutput> {
        std::iter::from_fn(|| s.poll_output()).collect()
    }

    fn tick(s: &mut ActionServerProtocol, t: f64, at: &[Point3<f64>]) -> Vec<ServerOutput> {
        for (u, q) in at.iter().enumerate() {
            s.handle_pose(u, t, *q).unwrap();
        }
        outputs(s)
    }

    fn has(out: &[ServerOutput], f: impl Fn(&ServerOutput) -> bool) -> bool {
        out.iter().any(f)
    }

    const UP: GoalId = [1; 16];
    const DOWN: GoalId = [2; 16];

    #[test]
    fn a_tick_is_complete_only_when_every_uav_reported_it() {
        let mut s = server(2, false);
        s.handle_pose(0, 0.0, p(-2.0, 1.0, 2.0)).unwrap();
        assert!(outputs(&mut s).is_empty());
        assert!(s.now() < 0.0);
        s.handle_pose(1, 0.0, p(-1.0, 1.0, 3.0)).unwrap();
        let out = outputs(&mut s);
        assert_eq!(s.now(), 0.0);
        assert!(has(&out, |o| matches!(o, ServerOutput::State { uav: 1 })));
        assert!(has(&out, |o| matches!(o, ServerOutput::Bubbles)));
        assert!(s.handle_pose(0, 0.02, p(f64::NAN, 0.0, 0.0)).is_err(), "a malformed pose is refused");
        assert!(s.handle_pose(2, 0.02, p(0.0, 0.0, 0.0)).is_err());
    }

    #[test]
    fn a_state_is_published_at_the_tick_any_of_its_fields_changes_and_else_once_a_period() {
        let options = ServerOptions { state_period_s: 100.0, ..ServerOptions::default() };
        let mut s = ActionServerProtocol::new(&thesis_world(), thesis_moves(), 2, options);
        let states = |out: &[ServerOutput]| -> Vec<usize> {
            out.iter()
                .filter_map(|o| match o {
                    ServerOutput::State { uav } => Some(*uav),
                    _ => None,
                })
                .collect()
        };
        let mut at = [p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0)];
        assert_eq!(states(&tick(&mut s, 0.0, &at)), [0, 1], "the first states");
        assert_eq!(states(&tick(&mut s, 0.02, &at)), [] as [usize; 0], "nothing changed");
        // A target.
        assert!(s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveBackward))).accepted);
        assert_eq!(states(&outputs(&mut s)), [0]);
        assert_eq!(states(&tick(&mut s, 0.04, &at)), [] as [usize; 0]);
        // A way-point.
        at[1] = p(-1.6, 1.0, 3.0);
        assert_eq!(states(&tick(&mut s, 0.06, &at)), [1]);
        assert_eq!(states(&tick(&mut s, 0.08, &at)), [] as [usize; 0], "a position within its way-point");
        // A collision, each UAV staying at its way-point.
        at = [p(-2.0, 1.0, 2.45), p(-2.0, 1.0, 2.55)];
        assert_eq!(states(&tick(&mut s, 0.10, &at)), [0, 1]);
        at = [p(-2.0, 1.0, 2.0), p(-2.0, 1.0, 3.0)];
        assert_eq!(states(&tick(&mut s, 0.12, &at)), [] as [usize; 0], "contact ended, the count stays");
        // The time code: a bubble deleted, then popped a while ago (2 s),
        // then back (3 s, no UAV near it).
        s.handle_delete_model("bubble_3").unwrap();
        assert_eq!(states(&outputs(&mut s)), [0, 1]);
        assert_eq!(states(&tick(&mut s, 0.14, &at)), [] as [usize; 0]);
        assert_eq!(states(&tick(&mut s, 2.0, &at)), [] as [usize; 0], "still recently popped");
        assert_eq!(states(&tick(&mut s, 2.2, &at)), [0, 1]);
        assert_eq!(states(&tick(&mut s, 3.2, &at)), [0, 1]);
        assert_eq!(states(&tick(&mut s, 3.4, &at)), [] as [usize; 0]);
        // The period, from each UAV's last state.
        assert_eq!(states(&tick(&mut s, 103.2, &at)), [0, 1]);
        // UAV 0's move timed out at that tick: its state without a target.
        assert_eq!(states(&tick(&mut s, 103.22, &at)), [0]);
        // Without republishing, only changes: no state after the period,
        // no periodic bubbles, no markers.
        s.set_republish(false);
        let out = tick(&mut s, 300.0, &at);
        assert_eq!(states(&out), [] as [usize; 0]);
        assert!(!has(&out, |o| matches!(o, ServerOutput::Bubbles | ServerOutput::Markers)), "{out:?}");
        at[0] = p(-2.0, 0.0, 3.0);
        assert_eq!(
            states(&tick(&mut s, 300.02, &at)),
            [0, 1],
            "a way-point, and so the direction of the other"
        );
        s.handle_delete_model("bubble_1").unwrap();
        let out = outputs(&mut s);
        assert_eq!(states(&out), [0, 1]);
        assert!(has(&out, |o| matches!(o, ServerOutput::Bubbles)), "the bubbles changed");
    }

    #[test]
    fn tick_0_is_acknowledged_in_real_time_too_once_every_uav_has_a_goal_and_no_tick_after() {
        let mut s = server(2, false);
        let at = [p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0)];
        let acks = |out: &[ServerOutput]| -> Vec<f64> {
            out.iter()
                .filter_map(|o| if let ServerOutput::TickAck { t } = o { Some(*t) } else { None })
                .collect()
        };
        assert!(acks(&tick(&mut s, 0.0, &at)).is_empty(), "no UAV has a goal yet");
        assert!(s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveBackward))).accepted);
        assert!(acks(&outputs(&mut s)).is_empty(), "UAV 1 has none");
        // Tick 0 again (the physics did not hear from the server yet).
        assert!(acks(&tick(&mut s, 0.0, &at)).is_empty());
        assert!(s.handle_goal(1, DOWN, Ok(MoveGoal::Step(Move::MoveDown))).accepted);
        assert_eq!(acks(&outputs(&mut s)), [0.0]);
        // Missed by the physics, tick 0 is acknowledged again; later ticks,
        // paced by the physics alone, never are.
        assert_eq!(acks(&tick(&mut s, 0.0, &at)), [0.0]);
        for k in 1..50 {
            assert!(acks(&tick(&mut s, f64::from(k) * 0.02, &at)).is_empty());
        }
    }

    #[test]
    fn a_whole_tick_at_once_is_its_poses_one_by_one() {
        let (mut by_pose, mut by_tick) = (server(2, true), server(2, true));
        let mut at = [p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0)];
        for k in 0..200 {
            let t = f64::from(k) * 0.02;
            if k == 1 {
                for s in [&mut by_pose, &mut by_tick] {
                    assert!(s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveBackward))).accepted);
                    assert!(s.handle_goal(1, DOWN, Ok(MoveGoal::Step(Move::MoveDown))).accepted);
                }
            }
            // Both fly towards their way-points, and one pose arrives early.
            at[0].y -= 0.01;
            at[1].z -= 0.01;
            by_tick.handle_tick(t, &at).unwrap();
            assert_eq!(outputs(&mut by_tick), tick(&mut by_pose, t, &at), "t = {t}");
            assert_eq!(by_tick.positions(), by_pose.positions());
        }
        // With a pose of a later tick waiting, the whole tick takes the queue.
        by_pose.handle_pose(0, 4.02, at[0]).unwrap();
        by_tick.handle_pose(0, 4.02, at[0]).unwrap();
        by_tick.handle_tick(4.0, &at).unwrap();
        assert_eq!(outputs(&mut by_tick), tick(&mut by_pose, 4.0, &at));
        assert!(by_tick.handle_tick(4.04, &[p(f64::NAN, 0.0, 0.0), at[1]]).is_err());
        // Finite poses whose sum overflows take the careful way, and are poses.
        let far = [p(f64::MAX, f64::MAX, 2.0), at[1]];
        by_tick.handle_tick(4.06, &far).unwrap();
        assert_eq!(outputs(&mut by_tick), tick(&mut by_pose, 4.06, &far));
    }

    #[test]
    fn ticks_on_their_way_together_are_assembled_in_order_and_a_lost_pose_passes_its_tick_over() {
        let mut s = server(2, false);
        let (a, b) = (p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0));
        // UAV 0's poses of two ticks come before UAV 1's first.
        s.handle_pose(0, 0.0, a).unwrap();
        s.handle_pose(0, 0.02, a).unwrap();
        s.handle_pose(1, 0.0, b).unwrap();
        assert_eq!(s.now(), 0.0);
        s.handle_pose(1, 0.02, b).unwrap();
        assert_eq!(s.now(), 0.02);
        // UAV 1's pose of 0.04 is lost: that tick is passed over at 0.06.
        s.handle_pose(0, 0.04, a).unwrap();
        s.handle_pose(0, 0.06, a).unwrap();
        s.handle_pose(1, 0.06, b).unwrap();
        assert_eq!(s.now(), 0.06);
        // A pose of a tick already run starts nothing again.
        s.handle_pose(0, 0.04, a).unwrap();
        s.handle_pose(1, 0.04, b).unwrap();
        assert_eq!(s.now(), 0.06);
    }

    #[test]
    fn goals_before_the_first_pose_off_the_grid_or_while_moving_are_rejected_with_a_reason() {
        let mut s = server(1, false);
        let v = s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        assert!(!v.accepted);
        assert!(has(
            &outputs(&mut s),
            |o| matches!(o, ServerOutput::Log { message, .. } if message.contains("no pose"))
        ));
        tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0)]);
        assert!(!s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveLeft))).accepted);
        assert!(
            !s.handle_goal(0, UP, move_goal(&thesis_world().grid, "fly_away", Point3::origin())).accepted
        );
        let v = s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        assert!(v.accepted);
        let out = outputs(&mut s);
        assert!(has(
            &out,
            |o| matches!(o, ServerOutput::Setpoint { uav: 0, position } if *position == p(-2.0, 1.0, 3.0))
        ));
        assert!(has(&out, |o| matches!(o, ServerOutput::Statuses { uav: 0 })));
        assert!(!s.handle_goal(0, DOWN, Ok(MoveGoal::Step(Move::MoveDown))).accepted, "already moving");
    }

    #[test]
    fn a_goal_sent_again_under_its_id_is_the_goal_the_server_has() {
        let mut s = server(1, false);
        tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0)]);
        let first = s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        outputs(&mut s);
        tick(&mut s, 1.0, &[p(-2.0, 1.0, 2.5)]);
        // A client restarted not knowing whether its goal came: the same
        // answer, and the move is not started again.
        assert_eq!(s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp))), first);
        assert!(outputs(&mut s).is_empty());
        tick(&mut s, 2.2, &[p(-2.0, 1.0, 2.95)]);
        assert_eq!(s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp))), first, "ended, still known");
        assert!(outputs(&mut s).is_empty());
        assert!(
            matches!(s.handle_result_request(0, UP), ResultAnswer::Ended(g) if g.status == GoalStatus::Succeeded)
        );
        assert!(s.handle_goal(0, DOWN, Ok(MoveGoal::Step(Move::MoveDown))).accepted, "a new goal");
        assert!(!s.handle_goal(3, UP, Ok(MoveGoal::Step(Move::MoveUp))).accepted, "no UAV 3");
    }

    #[test]
    fn feedback_result_and_late_result_requests() {
        let mut s = server(1, false);
        tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0)]);
        s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        outputs(&mut s);
        assert_eq!(s.handle_result_request(0, UP), ResultAnswer::Pending);
        assert_eq!(s.handle_result_request(0, DOWN), ResultAnswer::Unknown);
        // Half-way: feedback with the state, no result.
        let out = tick(&mut s, 1.0, &[p(-2.0, 1.0, 2.5)]);
        assert!(has(&out, |o| matches!(o, ServerOutput::Feedback { uav: 0, goal: UP })));
        assert!(!has(&out, |o| matches!(o, ServerOutput::GoalEnded { .. })));
        // Within the tolerance: the goal ends, succeeded.
        let out = tick(&mut s, 2.2, &[p(-2.0, 1.0, 2.95)]);
        assert!(has(&out, |o| matches!(o, ServerOutput::GoalEnded { uav: 0, goal: UP })));
        let ResultAnswer::Ended(g) = s.handle_result_request(0, UP) else { panic!("ended") };
        assert_eq!(g.status, GoalStatus::Succeeded);
        assert!(g.result.as_ref().unwrap().result.message().starts_with("reached way-point (-2, 1, 3)"));
    }

    #[test]
    fn a_move_that_cannot_finish_is_aborted_after_the_timeout_in_simulated_time() {
        let mut s = server(1, false);
        tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0)]);
        s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        outputs(&mut s);
        assert!(!has(&tick(&mut s, 9.98, &[p(-2.0, 1.0, 2.0)]), |o| matches!(
            o,
            ServerOutput::GoalEnded { .. }
        )));
        let out = tick(&mut s, 10.0, &[p(-2.0, 1.0, 2.0)]);
        assert!(has(
            &out,
            |o| matches!(o, ServerOutput::Log { severity: Severity::Warn, message } if message.contains("timed out"))
        ));
        assert_eq!(s.goal(0, UP).unwrap().status, GoalStatus::Aborted);
    }

    #[test]
    fn cancels_by_id_by_time_and_all_answer_as_rcl_does() {
        let mut s = server(1, false);
        tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0)]);
        let v = s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        outputs(&mut s);
        let other = CancelTarget { goal_id: Some(DOWN), accepted_up_to_ns: None };
        assert_eq!(s.handle_cancel(0, other).code, CancelCode::UnknownGoal);
        let too_early = CancelTarget { goal_id: None, accepted_up_to_ns: Some(v.stamp_ns - 1) };
        assert_eq!(s.handle_cancel(0, too_early).code, CancelCode::Rejected);
        let by_time = CancelTarget { goal_id: None, accepted_up_to_ns: Some(v.stamp_ns) };
        let a = s.handle_cancel(0, by_time);
        assert_eq!(a, CancelAnswer { code: CancelCode::None, canceling: vec![(UP, v.stamp_ns)] });
        let out = outputs(&mut s);
        assert!(
            has(
                &out,
                |o| matches!(o, ServerOutput::Setpoint { uav: 0, position } if *position == p(-2.0, 1.0, 2.0))
            ),
            "holds"
        );
        assert_eq!(s.goal(0, UP).unwrap().status, GoalStatus::Canceled);
        let by_id = CancelTarget { goal_id: Some(UP), accepted_up_to_ns: None };
        assert_eq!(s.handle_cancel(0, by_id).code, CancelCode::GoalTerminated);
        // All goals: with none running (move_forward leaves the grid, so it
        // is refused), nothing to cancel; then the next one that runs.
        tick(&mut s, 0.02, &[p(-2.0, 1.0, 2.0)]);
        s.handle_goal(0, DOWN, Ok(MoveGoal::Step(Move::MoveForward)));
        let all = CancelTarget::from_request([0; 16], 0);
        assert_eq!(s.handle_cancel(0, all).canceling.len(), 0, "move_forward left the grid: nothing runs");
        assert!(s.handle_goal(0, DOWN, Ok(MoveGoal::Step(Move::MoveRight))).accepted);
        assert_eq!(s.handle_cancel(0, all).canceling, vec![(DOWN, ns(0.02))]);
    }

    #[test]
    fn lockstep_releases_uav_1s_result_only_after_uav_0_has_its_next_goal() {
        let mut s = server(2, true);
        let out = tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0)]);
        assert!(!has(&out, |o| matches!(o, ServerOutput::TickAck { .. })), "no UAV has a goal yet");
        assert_eq!(s.waiting_for_goals(), Some((0.0, 0)));
        s.handle_goal(0, UP, Ok(MoveGoal::Step(Move::MoveUp)));
        assert!(!has(&outputs(&mut s), |o| matches!(o, ServerOutput::TickAck { .. })));
        s.handle_goal(1, DOWN, Ok(MoveGoal::Step(Move::MoveDown)));
        assert!(has(&outputs(&mut s), |o| matches!(o, ServerOutput::TickAck { t } if *t == 0.0)));
        // The physics sends the acknowledged tick again: acknowledged again.
        assert!(has(&tick(&mut s, 0.0, &[p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0)]), |o| matches!(
            o,
            ServerOutput::TickAck { .. }
        )));
        // Both moves end at t = 2.2: UAV 0's result, then nothing until its goal.
        let out = tick(&mut s, 2.2, &[p(-2.0, 1.0, 3.0), p(-1.0, 1.0, 2.0)]);
        assert!(has(&out, |o| matches!(o, ServerOutput::GoalEnded { uav: 0, .. })));
        assert!(!has(&out, |o| matches!(o, ServerOutput::GoalEnded { uav: 1, .. })));
        assert_eq!(s.waiting_for_goals(), Some((2.2, 0)));
        s.handle_goal(0, [3; 16], Ok(MoveGoal::Step(Move::MoveDown)));
        let out = outputs(&mut s);
        let ended_1 = out.iter().position(|o| matches!(o, ServerOutput::GoalEnded { uav: 1, .. })).unwrap();
        let state_0 = out.iter().position(|o| matches!(o, ServerOutput::State { uav: 0 })).unwrap();
        assert!(state_0 < ended_1, "UAV 1 learns UAV 0's new target before its own result");
        assert!(!has(&out, |o| matches!(o, ServerOutput::TickAck { .. })));
        s.handle_goal(1, [4; 16], Ok(MoveGoal::Step(Move::MoveUp)));
        assert!(has(&outputs(&mut s), |o| matches!(o, ServerOutput::TickAck { t } if *t == 2.2)));
        assert_eq!(s.waiting_for_goals(), None);
    }

    #[test]
    fn each_pop_is_one_reward_event_with_the_running_total() {
        let mut s = server(1, false);
        let out = tick(&mut s, 0.0, &[p(-2.0, 0.0, 2.0)]);
        let rewards: Vec<_> = out.iter().filter(|o| matches!(o, ServerOutput::Reward { .. })).collect();
        assert_eq!(rewards.len(), 1);
        assert!(
            matches!(rewards[0], ServerOutput::Reward { total: 1, pop, .. } if pop.uav == 0 && pop.bubble == 0)
        );
        assert!(s.handle_delete_model("bubble_2").is_ok());
        assert!(s.handle_delete_model("bubble_2").unwrap_err().contains("bubble_2"));
        assert!(has(&outputs(&mut s), |o| matches!(o, ServerOutput::Bubbles)));
    }
}
