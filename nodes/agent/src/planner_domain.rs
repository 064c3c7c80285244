//! The thesis's HTN domain (section 3.3, Figure 3.5) for the general
//! planner of `perpetua-htn`: `act` is `forage`, or else `repulsion`.
//!
//! - `forage`: the nearest available bubble (grid Manhattan distance, ties
//!   by bubble index) is the goal; `first_step` then `find_path`.
//! - `first_step`: one method per move, in the order left, right, backward,
//!   forward, down, up: a move that brings the goal nearer and is not
//!   blocked. When `find_path` fails, the planner backtracks to the next.
//! - `find_path`: done at the goal, else the first distance-reducing move
//!   that is not blocked, then `find_path` again, within `horizon` moves in
//!   all.
//! - `repulsion`: the first permissible move (on the grid, not blocked) that
//!   increases the Manhattan distance to the nearest other UAV's way-point.
//!
//! "Blocked" is another UAV's way-point or its move target.

use std::rc::Rc;
use std::sync::OnceLock;

use perpetua_htn::{Domain, PlanError, Task, Verbosity};
use perpetua_world::{Cell, Grid, Move, OtherUav};

/// The facts that do not change while one plan is made.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningFacts {
    /// The grid bounds.
    pub grid: Grid,
    /// Each bubble's way-point, in registry order.
    pub bubbles: Vec<Cell>,
    /// Each bubble's availability now.
    pub available: Vec<bool>,
    /// The other UAVs: way-points and move targets.
    pub others: Vec<OtherUav>,
    /// Most moves a foraging plan may take.
    pub horizon: u32,
}

impl PlanningFacts {
    fn blocked(&self, c: Cell) -> bool {
        self.others.iter().any(|o| o.waypoint == c || o.target == Some(c))
    }

    fn permissible(&self, c: Cell) -> bool {
        self.grid.contains(c) && !self.blocked(c)
    }
}

/// The planning state: the bindings an operator changes (this UAV's
/// way-point and how many moves the plan has so far) and the shared facts.
#[derive(Debug, Clone)]
pub struct PlanningState {
    /// This UAV's way-point as planned so far.
    pub me: Cell,
    /// Moves in the plan so far.
    pub moves: u32,
    /// What does not change during planning.
    pub facts: Rc<PlanningFacts>,
}

/// Task arguments: the planning UAV and, for foraging subtasks, the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskArgs {
    /// The UAV that plans.
    pub uav: usize,
    /// The goal way-point of `first_step` and `find_path`.
    pub goal: Option<Cell>,
}

fn apply_move<const M: usize>(s: &PlanningState, _: &TaskArgs) -> Option<PlanningState> {
    let next = s.me.step(Move::ALL[M]);
    s.facts.grid.contains(next).then(|| PlanningState {
        me: next,
        moves: s.moves + 1,
        facts: s.facts.clone(),
    })
}

fn goal_of(args: &TaskArgs) -> Cell {
    args.goal.expect("foraging subtasks carry their goal")
}

fn forage(s: &PlanningState, args: &TaskArgs) -> Option<Vec<Task<TaskArgs>>> {
    let f = &s.facts;
    let goal = f
        .bubbles
        .iter()
        .zip(&f.available)
        .filter(|(_, &available)| available)
        .map(|(&c, _)| c)
        .min_by_key(|c| s.me.manhattan(*c))?; // min_by_key keeps the first: ties by index
    let args = TaskArgs { goal: Some(goal), ..*args };
    Some(vec![Task::new("first_step", args), Task::new("find_path", args)])
}

/// A move that reduces the distance to the goal and is not blocked.
fn approaches(s: &PlanningState, mv: Move, goal: Cell) -> bool {
    let next = s.me.step(mv);
    next.manhattan(goal) < s.me.manhattan(goal) && s.facts.permissible(next)
}

fn first_step_via<const M: usize>(s: &PlanningState, args: &TaskArgs) -> Option<Vec<Task<TaskArgs>>> {
    let mv = Move::ALL[M];
    (s.moves < s.facts.horizon && approaches(s, mv, goal_of(args))).then(|| vec![Task::new(mv.name(), *args)])
}

fn at_goal(s: &PlanningState, args: &TaskArgs) -> Option<Vec<Task<TaskArgs>>> {
    (s.me == goal_of(args)).then(Vec::new)
}

fn advance(s: &PlanningState, args: &TaskArgs) -> Option<Vec<Task<TaskArgs>>> {
    let goal = goal_of(args);
    if s.me == goal || s.moves >= s.facts.horizon {
        return None;
    }
    let mv = Move::ALL.into_iter().find(|&mv| approaches(s, mv, goal))?;
    Some(vec![Task::new(mv.name(), *args), Task::new("find_path", *args)])
}

fn repulsion(s: &PlanningState, args: &TaskArgs) -> Option<Vec<Task<TaskArgs>>> {
    let f = &s.facts;
    let other = f.others.iter().min_by_key(|o| s.me.manhattan(o.waypoint))?.waypoint;
    let before = s.me.manhattan(other);
    let mv = Move::ALL.into_iter().find(|&mv| {
        let next = s.me.step(mv);
        f.permissible(next) && next.manhattan(other) > before
    })?;
    Some(vec![Task::new(mv.name(), *args)])
}

type UavDomain = Domain<PlanningState, TaskArgs>;

/// The domain, built once: it holds only function pointers.
pub fn uav_domain() -> &'static UavDomain {
    static DOMAIN: OnceLock<UavDomain> = OnceLock::new();
    DOMAIN.get_or_init(|| {
        let mut d = Domain::new();
        d.declare_operator(Move::ALL[0].name(), apply_move::<0>)
            .declare_operator(Move::ALL[1].name(), apply_move::<1>)
            .declare_operator(Move::ALL[2].name(), apply_move::<2>)
            .declare_operator(Move::ALL[3].name(), apply_move::<3>)
            .declare_operator(Move::ALL[4].name(), apply_move::<4>)
            .declare_operator(Move::ALL[5].name(), apply_move::<5>)
            .declare_methods("act", &[("forage", forage), ("repulsion", repulsion)])
            .declare_methods(
                "first_step",
                &[
                    ("first_step_move_left", first_step_via::<0>),
                    ("first_step_move_right", first_step_via::<1>),
                    ("first_step_move_backward", first_step_via::<2>),
                    ("first_step_move_forward", first_step_via::<3>),
                    ("first_step_move_down", first_step_via::<4>),
                    ("first_step_move_up", first_step_via::<5>),
                ],
            )
            .declare_methods("find_path", &[("at_goal", at_goal), ("advance", advance)]);
        d
    })
}

/// The plan for `uav` at way-point `me`: its moves, or `None`.
pub fn plan(uav: usize, me: Cell, facts: impl Into<Rc<PlanningFacts>>) -> Option<Vec<Move>> {
    plan_traced(uav, me, facts, Verbosity::Silent, &mut |_| {})
}

/// As [`plan`], with Pyhop's trace at `verbosity` written line by line to `sink`.
pub fn plan_traced(
    uav: usize,
    me: Cell,
    facts: impl Into<Rc<PlanningFacts>>,
    verbosity: Verbosity,
    sink: &mut dyn FnMut(&str),
) -> Option<Vec<Move>> {
    let state = PlanningState { me, moves: 0, facts: facts.into() };
    let tasks = [Task::new("act", TaskArgs { uav, goal: None })];
    let result: Result<_, PlanError> = uav_domain().plan_traced(&state, &tasks, verbosity, sink);
    let plan = result.expect("the UAV domain declares every task it uses")?;
    Some(plan.iter().map(|t| Move::from_name(t.name).expect("operators are moves")).collect())
}

#[cfg(test)]
mod tests;
