//! The action server's logic, without ROS: the laws of the environment,
//! credit of rewards, the UAVs' moves (goal, completion, timeout, cancel)
//! and each UAV's state. The in-process engine calls it directly; the
//! `action_server` node wraps it in topics, services and actions.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::config::{MoveParams, WorldConfig, TIME_EPSILON};
use crate::grid::{Cell, Move};
use crate::laws::{LawsOutcome, World};
use crate::state::{Direction, UavState};

/// What a move goal asks for: one of the six moves, or a way-point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MoveGoal {
    /// One grid step from the UAV's current way-point.
    Step(Move),
    /// Fly to this way-point of the grid.
    Waypoint(Cell),
}

/// Why a move goal was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MoveRejection {
    /// No such UAV.
    #[error("there is no UAV {uav}; UAV ids are 0 to {}", .count - 1)]
    UnknownUav {
        /// The id asked for.
        uav: usize,
        /// How many UAVs there are.
        count: usize,
    },
    /// The UAV is executing a move already.
    #[error("UAV {uav} is already moving to {target:?}; wait for its result or cancel it")]
    AlreadyMoving {
        /// The UAV.
        uav: usize,
        /// Its current target.
        target: Cell,
    },
    /// The move would leave the grid.
    #[error("{goal} from way-point {from:?} would leave the grid")]
    OffGrid {
        /// The goal, as text.
        goal: String,
        /// Where the UAV is.
        from: Cell,
    },
}

/// A move being executed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActiveMove {
    /// The goal as asked.
    pub goal: MoveGoal,
    /// The way-point flown to.
    pub target: Cell,
    /// When it started (simulated seconds).
    pub started_at: f64,
}

/// How a move ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MoveEnd {
    /// Within the way-point tolerance of the target.
    Reached,
    /// Not complete within the move timeout.
    TimedOut,
    /// Canceled by the client.
    Canceled,
}

/// The move's result: the thesis's `execute_action()` returning
/// `success_status, next_state`, with the reward credited during the move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveResult {
    /// The UAV.
    pub uav: usize,
    /// The move that ended.
    pub active: ActiveMove,
    /// How it ended.
    pub end: MoveEnd,
    /// What the outcome's text says ([`Self::message`]), kept as numbers:
    /// formatting it at each move's end was 4% of the experiment's
    /// instructions.
    pub outcome: MoveOutcome,
    /// Bubbles credited to this UAV since its decision, up to this tick.
    pub reward: u32,
    /// The state reached.
    pub state: UavState,
}

/// The numbers of a move's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MoveOutcome {
    /// The target way-point, m.
    pub waypoint: [f64; 3],
    /// Simulated time since the move started, s.
    pub elapsed: f64,
    /// Distance left to the way-point, m.
    pub distance_left: f64,
    /// The move timeout, s.
    pub timeout: f64,
}

impl MoveResult {
    /// Whether the target was reached.
    pub fn success(&self) -> bool {
        self.end == MoveEnd::Reached
    }

    /// Human-readable outcome, e.g. `reached way-point (-2, 1, 3) in 2.20 s`.
    pub fn message(&self) -> String {
        let MoveOutcome { waypoint: [x, y, z], elapsed, distance_left, timeout } = self.outcome;
        match self.end {
            MoveEnd::Reached => format!("reached way-point ({x}, {y}, {z}) in {elapsed:.2} s"),
            MoveEnd::TimedOut => {
                format!("timed out after {timeout} s, {distance_left:.3} m from way-point ({x}, {y}, {z})")
            }
            MoveEnd::Canceled => "canceled".to_owned(),
        }
    }
}

/// What the planner knows of another UAV: where it is and where it goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OtherUav {
    /// Its id.
    pub uav: usize,
    /// Its way-point.
    pub waypoint: Cell,
    /// Its move target, when it is moving.
    pub target: Option<Cell>,
}

/// The action server: world, moves and credits of every UAV.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ActionServer {
    world: World,
    moves: MoveParams,
    active: Vec<Option<ActiveMove>>,
    /// Bubbles credited since the UAV's last decision: its running move's reward.
    reward_since_decision: Vec<u32>,
    /// All bubbles credited to each UAV (pops).
    pops: Vec<u32>,
    off_target_pops: u64,
}

impl ActionServer {
    /// A fresh world with all bubbles available and every UAV idle.
    pub fn new(config: &WorldConfig, moves: MoveParams, uavs: usize) -> Self {
        Self {
            world: World::new(config, uavs),
            moves,
            active: vec![None; uavs],
            reward_since_decision: vec![0; uavs],
            pops: vec![0; uavs],
            off_target_pops: 0,
        }
    }

    /// The world (bubbles, collisions).
    #[inline]
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Mutable world, for the bubble services.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Number of UAVs.
    pub fn uav_count(&self) -> usize {
        self.active.len()
    }

    /// Pops credited to each UAV.
    pub fn pops(&self) -> &[u32] {
        &self.pops
    }

    /// Pops by a UAV that was not flying to (or holding at) the bubble's
    /// way-point: the thesis's occasional pop from a neighbouring way-point.
    pub fn off_target_pops(&self) -> u64 {
        self.off_target_pops
    }

    /// The move a UAV is executing.
    #[inline]
    pub fn active_move(&self, uav: usize) -> Option<&ActiveMove> {
        self.active.get(uav).and_then(Option::as_ref)
    }

    /// Applies the laws at `t` and credits each pop to its UAV.
    #[inline]
    pub fn apply_laws(&mut self, t: f64, positions: &[Point3<f64>]) -> LawsOutcome {
        let outcome = self.world.apply_laws(t, positions);
        let grid = &self.world.config().grid;
        for pop in &outcome.pops {
            self.pops[pop.uav] += 1;
            self.reward_since_decision[pop.uav] += 1;
            // A UAV pops a bubble it flies to almost as soon as it sets off
            // (the radius nearly reaches the neighbouring way-point), so
            // what counts is where it was going, not where it is.
            let aim =
                self.active[pop.uav].map_or_else(|| grid.nearest_cell(&positions[pop.uav]), |m| m.target);
            self.off_target_pops += u64::from(aim != self.world.bubbles()[pop.bubble].cell);
        }
        outcome
    }

    /// The state of `uav` at `t` (docs/learning.md).
    pub fn state_of(&self, uav: usize, t: f64, positions: &[Point3<f64>]) -> UavState {
        let cells = self.cells(positions);
        UavState {
            waypoint: cells[uav],
            time_rewards: (0..self.world.bubbles().len()).map(|i| self.world.time_reward(i, t)).collect(),
            direction: self.direction(uav, positions, &cells),
        }
    }

    /// The way-point of each UAV at `positions`.
    pub fn cells(&self, positions: &[Point3<f64>]) -> Vec<Cell> {
        positions.iter().map(|p| self.world.config().grid.nearest_cell(p)).collect()
    }

    /// The direction of the nearest horizontally adjacent other UAV (lowest
    /// id on ties). Distances are measured only when two are adjacent.
    pub fn direction(&self, uav: usize, positions: &[Point3<f64>], cells: &[Cell]) -> Direction {
        let me = cells[uav];
        // (the other UAV, its direction, its distance once measured)
        let mut best: Option<(usize, Direction, Option<f64>)> = None;
        for (other, &cell) in cells.iter().enumerate() {
            if other == uav {
                continue;
            }
            let direction = Direction::between(me, cell);
            if direction == Direction::None {
                continue;
            }
            match &mut best {
                None => best = Some((other, direction, None)),
                Some((b, bdir, bd)) => {
                    let best_d = *bd.get_or_insert_with(|| (positions[*b] - positions[uav]).norm());
                    let d = (positions[other] - positions[uav]).norm();
                    if d < best_d {
                        (*b, *bdir, *bd) = (other, direction, Some(d));
                    }
                }
            }
        }
        best.map_or(Direction::None, |(_, d, _)| d)
    }

    /// What `uav`'s planner knows of every other UAV.
    pub fn others(&self, uav: usize, positions: &[Point3<f64>]) -> Vec<OtherUav> {
        let grid = &self.world.config().grid;
        (0..positions.len())
            .filter(|&o| o != uav)
            .map(|o| OtherUav {
                uav: o,
                waypoint: grid.nearest_cell(&positions[o]),
                target: self.active[o].map(|m| m.target),
            })
            .collect()
    }

    /// Accepts a move goal at `t` and returns the setpoint to fly to, or
    /// says why the goal is refused. The reward of the move counts from the
    /// UAV's last decision, so call this in the tick of that decision.
    pub fn start_move(
        &mut self,
        uav: usize,
        goal: MoveGoal,
        t: f64,
        positions: &[Point3<f64>],
    ) -> Result<Point3<f64>, MoveRejection> {
        let count = self.active.len();
        let slot = self.active.get(uav).ok_or(MoveRejection::UnknownUav { uav, count })?;
        if let Some(m) = slot {
            return Err(MoveRejection::AlreadyMoving { uav, target: m.target });
        }
        let grid = &self.world.config().grid;
        let from = grid.nearest_cell(&positions[uav]);
        let target = match goal {
            MoveGoal::Step(mv) => from.step(mv),
            MoveGoal::Waypoint(c) => c,
        };
        if !grid.contains(target) {
            let goal = match goal {
                MoveGoal::Step(mv) => mv.name().to_owned(),
                MoveGoal::Waypoint(c) => format!("way-point {c:?}"),
            };
            return Err(MoveRejection::OffGrid { goal, from });
        }
        let setpoint = grid.position(target);
        self.active[uav] = Some(ActiveMove { goal, target, started_at: t });
        Ok(setpoint)
    }

    /// Feedback on a running move: the position and the distance left.
    pub fn feedback(&self, uav: usize, positions: &[Point3<f64>]) -> Option<(Point3<f64>, f64)> {
        let m = self.active_move(uav)?;
        let p = positions[uav];
        Some((p, (self.world.config().grid.position(m.target) - p).norm()))
    }

    /// Ends `uav`'s move if it is complete or has timed out at `t`.
    #[inline]
    pub fn finish_move(&mut self, uav: usize, t: f64, positions: &[Point3<f64>]) -> Option<MoveResult> {
        let m = self.active[uav].as_ref()?;
        let outcome = self.outcome(uav, m, t, positions);
        let end = if outcome.distance_left <= self.moves.waypoint_tolerance {
            MoveEnd::Reached
        } else if outcome.elapsed + TIME_EPSILON >= self.moves.move_timeout_s {
            MoveEnd::TimedOut
        } else {
            return None;
        };
        let m = *m;
        Some(self.end_move(uav, m, end, outcome, t, positions))
    }

    /// Cancels `uav`'s move: the result and where to hold (the way-point
    /// reached so far), or `None` when it is not moving.
    pub fn cancel_move(
        &mut self,
        uav: usize,
        t: f64,
        positions: &[Point3<f64>],
    ) -> Option<(MoveResult, Point3<f64>)> {
        let m = self.active.get(uav).copied().flatten()?;
        let outcome = self.outcome(uav, &m, t, positions);
        let result = self.end_move(uav, m, MoveEnd::Canceled, outcome, t, positions);
        let hold = self.world.config().grid.position(result.state.waypoint);
        Some((result, hold))
    }

    fn end_move(
        &mut self,
        uav: usize,
        active: ActiveMove,
        end: MoveEnd,
        outcome: MoveOutcome,
        t: f64,
        positions: &[Point3<f64>],
    ) -> MoveResult {
        self.active[uav] = None;
        let reward = std::mem::take(&mut self.reward_since_decision[uav]);
        MoveResult { uav, active, end, outcome, reward, state: self.state_of(uav, t, positions) }
    }

    /// Where `uav`'s move `m` stands at `t`: what decides whether it ended,
    /// and what its result says.
    fn outcome(&self, uav: usize, m: &ActiveMove, t: f64, positions: &[Point3<f64>]) -> MoveOutcome {
        let waypoint = self.world.config().grid.position(m.target);
        MoveOutcome {
            waypoint: waypoint.into(),
            elapsed: t - m.started_at,
            distance_left: (waypoint - positions[uav]).norm(),
            timeout: self.moves.move_timeout_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::TimeReward;
    use crate::testing::{thesis_moves, thesis_world};

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    #[test]
    fn a_move_is_accepted_completed_and_credited() {
        let mut s = ActionServer::new(&thesis_world(), thesis_moves(), 2);
        let mut at = [p(-2.0, 1.0, 2.0), p(-1.0, 1.0, 3.0)];
        let sp = s.start_move(0, MoveGoal::Step(Move::MoveBackward), 0.0, &at).unwrap();
        assert_eq!(sp, p(-2.0, 0.0, 2.0));
        assert!(matches!(
            s.start_move(0, MoveGoal::Step(Move::MoveLeft), 0.0, &at),
            Err(MoveRejection::AlreadyMoving { .. })
        ));
        assert!(s.finish_move(0, 1.0, &at).is_none());
        at[0] = p(-2.0, 0.05, 2.0);
        let laws = s.apply_laws(2.0, &at);
        assert_eq!(laws.pops.len(), 1);
        let result = s.finish_move(0, 2.0, &at).expect("complete");
        assert!(result.success());
        assert_eq!(result.reward, 1);
        assert_eq!(result.state.waypoint, Cell::new(0, 0, 0));
        assert_eq!(result.state.time_rewards[0], TimeReward::RecentlyPopped);
        assert_eq!(s.pops(), &[1, 0]);
        // The next move's reward starts from zero.
        s.start_move(0, MoveGoal::Step(Move::MoveRight), 2.0, &at).unwrap();
        at[0] = p(-1.0, 0.0, 2.0);
        assert_eq!(s.finish_move(0, 4.0, &at).unwrap().reward, 0);
    }

    #[test]
    fn off_grid_and_unknown_uav_are_refused_with_a_reason() {
        let mut s = ActionServer::new(&thesis_world(), thesis_moves(), 1);
        let at = [p(-2.0, 1.0, 2.0)];
        let err = s.start_move(0, MoveGoal::Step(Move::MoveLeft), 0.0, &at).unwrap_err();
        assert!(err.to_string().contains("move_left from way-point"), "{err}");
        assert!(s.start_move(0, MoveGoal::Waypoint(Cell::new(5, 0, 0)), 0.0, &at).is_err());
        assert!(s
            .start_move(3, MoveGoal::Step(Move::MoveUp), 0.0, &at)
            .unwrap_err()
            .to_string()
            .contains("UAV ids are 0 to 0"));
        assert!(s.active_move(0).is_none());
    }

    #[test]
    fn a_move_that_cannot_finish_times_out() {
        let mut s = ActionServer::new(&thesis_world(), thesis_moves(), 1);
        let at = [p(-2.0, 1.0, 2.0)];
        s.start_move(0, MoveGoal::Step(Move::MoveUp), 1.0, &at).unwrap();
        assert!(s.finish_move(0, 10.98, &at).is_none());
        let r = s.finish_move(0, 11.0, &at).unwrap();
        assert_eq!(r.end, MoveEnd::TimedOut);
        assert!(r.message().contains("timed out after 10 s"), "{}", r.message());
    }

    #[test]
    fn cancel_holds_at_the_current_waypoint() {
        let mut s = ActionServer::new(&thesis_world(), thesis_moves(), 1);
        let at = [p(-2.0, 1.0, 2.0)];
        assert!(s.cancel_move(0, 0.0, &at).is_none());
        s.start_move(0, MoveGoal::Step(Move::MoveUp), 0.0, &at).unwrap();
        let (r, hold) = s.cancel_move(0, 0.5, &[p(-2.0, 1.0, 2.3)]).unwrap();
        assert_eq!(r.end, MoveEnd::Canceled);
        assert_eq!(hold, p(-2.0, 1.0, 2.0));
        assert!(s.active_move(0).is_none());
    }

    #[test]
    fn state_direction_and_planner_view() {
        let mut s = ActionServer::new(&thesis_world(), thesis_moves(), 3);
        let at = [p(-2.0, 1.0, 2.0), p(-1.0, 1.02, 2.0), p(-2.0, 0.0, 2.05)];
        // UAV 1 (+x, 1.0002 m) is nearer than UAV 2 (-y, 1.0012 m).
        assert_eq!(s.state_of(0, 0.0, &at).direction, Direction::PositiveX);
        s.start_move(1, MoveGoal::Step(Move::MoveUp), 0.0, &at).unwrap();
        let others = s.others(0, &at);
        assert_eq!(others.len(), 2);
        assert_eq!(others[0].target, Some(Cell::new(1, 1, 1)));
        assert_eq!(others[1].target, None);
    }
}
