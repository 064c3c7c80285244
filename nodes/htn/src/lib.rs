//! A general, totally-ordered HTN planner in the style of Pyhop / SHOP.
//!
//! Pyhop (Nau, 2013) represents the world as ordinary variable bindings and
//! plans by depth-first decomposition of a task list: a primitive task is
//! applied by its operator (which returns the new state or fails), a
//! compound task is replaced by the subtasks of the first of its methods that
//! applies, and when the rest of the list cannot be planned the search
//! backtracks to the next method. This crate is that algorithm with Rust
//! types: the state is any `Clone` value, the task arguments any `Clone`
//! value, operators and methods plain functions. It knows nothing of UAVs;
//! the thesis's foraging/repulsion domain lives in `perpetua-agent`.
//!
//! ```
//! use perpetua_htn::{Domain, Task};
//!
//! #[derive(Clone, Debug)]
//! struct Counter(u32);
//!
//! fn increment(s: &Counter, _: &()) -> Option<Counter> {
//!     (s.0 < 3).then(|| Counter(s.0 + 1))
//! }
//! fn count_up(s: &Counter, _: &()) -> Option<Vec<Task<()>>> {
//!     (s.0 < 3).then(|| vec![Task::new("increment", ()), Task::new("count", ())])
//! }
//! fn done(s: &Counter, _: &()) -> Option<Vec<Task<()>>> {
//!     (s.0 == 3).then(Vec::new)
//! }
//!
//! let mut domain = Domain::new();
//! domain.declare_operator("increment", increment);
//! domain.declare_methods("count", &[("done", done), ("count_up", count_up)]);
//! let plan = domain.plan(&Counter(1), &[Task::new("count", ())]).unwrap().unwrap();
//! assert_eq!(plan.len(), 2);
//! ```
#![warn(missing_docs, unreachable_pub)]

use std::fmt::{self, Debug, Write as _};

/// A task: a name and its arguments, as Pyhop's tuples `('name', arg, ...)`.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Task<A> {
    /// The operator's or compound task's name.
    pub name: &'static str,
    /// The task's arguments.
    pub args: A,
}

impl<A> Task<A> {
    /// A task named `name` with arguments `args`.
    pub const fn new(name: &'static str, args: A) -> Self {
        Self { name, args }
    }
}

impl<A: Debug> Debug for Task<A> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "('{}', {:?})", self.name, self.args)
    }
}

/// An operator: the new state after the primitive task, or `None` when its
/// preconditions do not hold.
pub type Operator<S, A> = fn(&S, &A) -> Option<S>;

/// A method: the subtasks that accomplish the compound task in this state,
/// or `None` when the method does not apply.
pub type Method<S, A> = fn(&S, &A) -> Option<Vec<Task<A>>>;

/// A compound task's methods, in the order they are tried, each named for the trace.
pub type Methods<S, A> = Vec<(&'static str, Method<S, A>)>;

/// A plan: the primitive tasks (operator applications) in order.
pub type Plan<A> = Vec<Task<A>>;

/// Why planning could not even be attempted to the end.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// A task names neither an operator nor a compound task of the domain.
    #[error("task '{0}' is neither an operator nor a compound task of the domain")]
    UnknownTask(&'static str),
}

/// How much of the search to report, as Pyhop's `verbose` argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum Verbosity {
    /// Report nothing (Pyhop's 0).
    #[default]
    Silent = 0,
    /// The initial state and tasks, and the answer (Pyhop's 1).
    Answer = 1,
    /// Also the task list at each depth (Pyhop's 2).
    Depths = 2,
    /// Also every operator application, new state and method instance (Pyhop's 3).
    Steps = 3,
}

impl TryFrom<u8> for Verbosity {
    type Error = String;
    fn try_from(level: u8) -> Result<Self, String> {
        match level {
            0 => Ok(Self::Silent),
            1 => Ok(Self::Answer),
            2 => Ok(Self::Depths),
            3 => Ok(Self::Steps),
            other => Err(format!("verbosity {other} is not one of 0, 1, 2, 3")),
        }
    }
}

/// The planning domain: its operators and, for each compound task, its
/// methods in the order they are tried.
pub struct Domain<S, A> {
    operators: Vec<(&'static str, Operator<S, A>)>,
    methods: Vec<(&'static str, Methods<S, A>)>,
}

impl<S, A> Default for Domain<S, A> {
    fn default() -> Self {
        Self { operators: Vec::new(), methods: Vec::new() }
    }
}

enum Kind<'d, S, A> {
    Primitive(Operator<S, A>),
    Compound(&'d [(&'static str, Method<S, A>)]),
}

/// One entry of the agenda: a task and the index of the entry after it.
/// The agenda is a linked list in an arena so that decomposing a task and
/// backtracking out of it cost a push and a truncate, not a copy of the list.
#[derive(Clone)]
struct AgendaNode<A> {
    task: Task<A>,
    next: Option<usize>,
}

/// Receives what the search does; the silent observer compiles to nothing.
trait Observer<S, A> {
    const ENABLED: bool;
    fn depth_tasks(&mut self, _depth: usize, _tasks: &[&Task<A>]) {}
    fn returns_plan(&mut self, _depth: usize, _plan: &[Task<A>]) {}
    fn action(&mut self, _depth: usize, _task: &Task<A>, _new_state: &S) {}
    fn method(&mut self, _depth: usize, _method: &str, _subtasks: &[Task<A>]) {}
    fn failure(&mut self, _depth: usize) {}
}

struct Silent;
impl<S, A> Observer<S, A> for Silent {
    const ENABLED: bool = false;
}

/// Writes Pyhop's trace lines, at Pyhop's verbosity levels.
struct Tracer<'t> {
    verbosity: Verbosity,
    sink: &'t mut dyn FnMut(&str),
}

impl<S: Debug, A: Debug> Observer<S, A> for Tracer<'_> {
    const ENABLED: bool = true;
    fn depth_tasks(&mut self, depth: usize, tasks: &[&Task<A>]) {
        if self.verbosity >= Verbosity::Depths {
            (self.sink)(&format!("depth {depth} tasks {tasks:?}"));
        }
    }
    fn returns_plan(&mut self, depth: usize, plan: &[Task<A>]) {
        if self.verbosity >= Verbosity::Steps {
            (self.sink)(&format!("depth {depth} returns plan {plan:?}"));
        }
    }
    fn action(&mut self, depth: usize, task: &Task<A>, new_state: &S) {
        if self.verbosity >= Verbosity::Steps {
            (self.sink)(&format!("depth {depth} action {task:?}"));
            (self.sink)(&format!("depth {depth} new state: {new_state:?}"));
        }
    }
    fn method(&mut self, depth: usize, method: &str, subtasks: &[Task<A>]) {
        if self.verbosity >= Verbosity::Steps {
            (self.sink)(&format!("depth {depth} method {method} new tasks: {subtasks:?}"));
        }
    }
    fn failure(&mut self, depth: usize) {
        if self.verbosity >= Verbosity::Steps {
            (self.sink)(&format!("depth {depth} returns failure"));
        }
    }
}

impl<S: Clone, A: Clone> Domain<S, A> {
    /// An empty domain.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares (or replaces) the operator for the primitive task `name`.
    pub fn declare_operator(&mut self, name: &'static str, operator: Operator<S, A>) -> &mut Self {
        match self.operators.iter_mut().find(|(n, _)| *n == name) {
            Some(entry) => entry.1 = operator,
            None => self.operators.push((name, operator)),
        }
        self
    }

    /// Declares (or replaces) the methods of the compound task `task`, in the
    /// order the planner tries them; each has a name for the trace.
    pub fn declare_methods(
        &mut self,
        task: &'static str,
        methods: &[(&'static str, Method<S, A>)],
    ) -> &mut Self {
        let methods = methods.to_vec();
        match self.methods.iter_mut().find(|(n, _)| *n == task) {
            Some(entry) => entry.1 = methods,
            None => self.methods.push((task, methods)),
        }
        self
    }

    /// The names of the declared operators, in declaration order.
    pub fn operator_names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.operators.iter().map(|(n, _)| *n)
    }

    fn kind(&self, name: &'static str) -> Option<Kind<'_, S, A>> {
        // Domains have a handful of tasks: a scan beats hashing here.
        if let Some((_, op)) = self.operators.iter().find(|(n, _)| *n == name) {
            return Some(Kind::Primitive(*op));
        }
        self.methods.iter().find(|(n, _)| *n == name).map(|(_, ms)| Kind::Compound(ms.as_slice()))
    }

    /// Plans `tasks` from `state`: `Ok(Some(plan))`, `Ok(None)` when no
    /// decomposition succeeds, or an error for a task the domain lacks.
    pub fn plan(&self, state: &S, tasks: &[Task<A>]) -> Result<Option<Plan<A>>, PlanError> {
        self.run(state, tasks, &mut Silent)
    }

    /// As [`Domain::plan`], writing Pyhop's trace at `verbosity` line by
    /// line to `sink` (the planner does no I/O of its own).
    pub fn plan_traced(
        &self,
        state: &S,
        tasks: &[Task<A>],
        verbosity: Verbosity,
        sink: &mut dyn FnMut(&str),
    ) -> Result<Option<Plan<A>>, PlanError>
    where
        S: Debug,
        A: Debug,
    {
        if verbosity == Verbosity::Silent {
            return self.plan(state, tasks);
        }
        let mut header = String::new();
        let _ = write!(
            header,
            "** pyhop, verbose={}: **\n   state = {state:?}\n   tasks = {tasks:?}",
            verbosity as u8
        );
        sink(&header);
        let result = {
            let mut tracer = Tracer { verbosity, sink };
            self.run(state, tasks, &mut tracer)
        };
        match &result {
            Ok(Some(plan)) => sink(&format!("** result = {plan:?}\n")),
            Ok(None) => sink("** result = False\n"),
            Err(e) => sink(&format!("** error = {e}\n")),
        }
        result
    }

    fn run<O: Observer<S, A>>(
        &self,
        state: &S,
        tasks: &[Task<A>],
        observer: &mut O,
    ) -> Result<Option<Plan<A>>, PlanError> {
        let mut arena: Vec<AgendaNode<A>> = Vec::with_capacity(16);
        let mut head = None;
        for task in tasks.iter().rev() {
            arena.push(AgendaNode { task: task.clone(), next: head });
            head = Some(arena.len() - 1);
        }
        let mut plan = Vec::new();
        let found = self.seek(state, head, &mut arena, &mut plan, 0, observer)?;
        Ok(found.then_some(plan))
    }

    /// Pyhop's `seek_plan`: depth-first over the agenda starting at `head`.
    fn seek<O: Observer<S, A>>(
        &self,
        state: &S,
        head: Option<usize>,
        arena: &mut Vec<AgendaNode<A>>,
        plan: &mut Plan<A>,
        depth: usize,
        observer: &mut O,
    ) -> Result<bool, PlanError> {
        if O::ENABLED {
            let mut listed = Vec::new();
            let mut at = head;
            while let Some(i) = at {
                listed.push(&arena[i].task);
                at = arena[i].next;
            }
            observer.depth_tasks(depth, &listed);
        }
        let Some(index) = head else {
            observer.returns_plan(depth, plan);
            return Ok(true);
        };
        let AgendaNode { task, next } = arena[index].clone();
        match self.kind(task.name) {
            Some(Kind::Primitive(operator)) => {
                if let Some(new_state) = operator(state, &task.args) {
                    observer.action(depth, &task, &new_state);
                    plan.push(task);
                    if self.seek(&new_state, next, arena, plan, depth + 1, observer)? {
                        return Ok(true);
                    }
                    plan.pop();
                }
            }
            Some(Kind::Compound(methods)) => {
                for (method_name, method) in methods {
                    let Some(subtasks) = method(state, &task.args) else {
                        continue;
                    };
                    observer.method(depth, method_name, &subtasks);
                    let mark = arena.len();
                    let mut sub_head = next;
                    for subtask in subtasks.into_iter().rev() {
                        arena.push(AgendaNode { task: subtask, next: sub_head });
                        sub_head = Some(arena.len() - 1);
                    }
                    if self.seek(state, sub_head, arena, plan, depth + 1, observer)? {
                        return Ok(true);
                    }
                    arena.truncate(mark);
                }
            }
            None => return Err(PlanError::UnknownTask(task.name)),
        }
        observer.failure(depth);
        Ok(false)
    }
}

#[cfg(test)]
mod tests;
