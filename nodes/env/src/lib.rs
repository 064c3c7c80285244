//! The perpetual sparse reward problem as a multi-agent RL environment,
//! the semantics behind perpetua's PettingZoo environment
//! (docs/python-environment.md): the in-process engine with the UAVs'
//! decisions taken from outside.
//!
//! A step is semi-Markov: it runs the world until at least one UAV awaits
//! a decision. Agents are UAV ids `0..uavs`; an action is an index into
//! [`Move::ALL`]. Observations are the thesis's state (its fields, its
//! dense index) and the action mask of the moves that stay on the grid.
//! Rewards are the bubbles credited to each UAV in the step. An episode is
//! truncated at its duration, never terminated. [`Env`] is the parallel
//! form (every acting UAV decides at once); [`Env::select`] and
//! [`Env::act`] give the turn-based (AEC) form over it.
#![warn(missing_docs)]

use perpetua_engine::config::Config;
use perpetua_engine::episode::NoObserver;
use perpetua_engine::seeds::{splitmix64, stream_seed_labelled, Component};
use perpetua_engine::Engine;
use perpetua_world::{moves_text, Cell, Move, OtherUav, StateSpace, UavState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What a call got wrong; the message names the agent, the argument and
/// what is allowed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    /// A bad argument (Python's ValueError).
    #[error("{0}")]
    Invalid(String),
    /// A call the episode's state does not allow: before the first reset,
    /// or after the episode's end (Python's ResetNeeded).
    #[error("{0}")]
    ResetNeeded(String),
}

/// What a step does with an action that leaves the grid or the action
/// space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IllegalAction {
    /// Refuse the step ([`EnvError::Invalid`], naming the agent).
    #[default]
    Raise,
    /// Drop the action: the agent acts again in the next step, at the same
    /// simulated time (in lockstep the world waits for its move); the
    /// others' actions stand. [`Env::dropped`] says whose were dropped.
    Drop,
}

impl IllegalAction {
    /// The mode's name: "raise" or "drop".
    pub fn name(self) -> &'static str {
        match self {
            IllegalAction::Raise => "raise",
            IllegalAction::Drop => "drop",
        }
    }

    /// The mode named `name`, or the error naming the two.
    pub fn from_name(name: &str) -> Result<Self, EnvError> {
        [IllegalAction::Raise, IllegalAction::Drop].into_iter().find(|m| m.name() == name).ok_or_else(|| {
            EnvError::Invalid(format!("illegal action mode {name:?} is not \"raise\" or \"drop\""))
        })
    }
}

/// One agent's episode so far, as the built-in agents' telemetry counts
/// it: pops, the cumulative reward over finished moves, the states decided
/// in, decisions, and actions dropped as illegal.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentStats {
    /// Bubbles credited to the agent.
    pub pops: u32,
    /// Σ d^k r_k over its finished moves (d = `agent.reward_discount`).
    pub cumulative_reward: f64,
    /// Distinct states it decided in.
    pub states_visited: usize,
    /// Decisions taken.
    pub decisions: u64,
    /// Actions dropped as illegal ([`IllegalAction::Drop`]).
    pub illegal_actions: u64,
}

/// One UAV's observation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Observation {
    /// Way-point ix, iy, iz; one time reward per bubble (0 recently popped,
    /// 1 popped a while ago, 2 available); the direction of the adjacent
    /// other UAV (0-4).
    pub fields: Vec<i64>,
    /// The state's dense index.
    pub state_index: u64,
    /// 1 for each move that stays on the grid, in [`Move::ALL`] order.
    pub action_mask: Vec<i8>,
}

/// The observation's fields of a state: way-point, one time reward per
/// bubble as its digit of the dense index, the direction.
pub fn fields(s: &UavState) -> Vec<i64> {
    let mut f = vec![i64::from(s.waypoint.ix), i64::from(s.waypoint.iy), i64::from(s.waypoint.iz)];
    // each time reward as its digit of the dense index: 0 recently popped,
    // 1 popped a while ago, 2 available (the thesis's values 0, 2, 3)
    f.extend(s.time_rewards.iter().map(|&t| t.code() as i64));
    f.push(i64::from(s.direction.value()));
    f
}

/// One episode.
struct Episode {
    engine: Engine,
    seed: u64,
    starts: Vec<Cell>,
    /// The UAVs whose decisions are awaited, in id order.
    acting: Vec<usize>,
    /// Bubbles credited to each UAV by the end of the last step.
    pops: Vec<u32>,
    /// Credited in the last step, as the step's rewards give them.
    rewards: Vec<u32>,
    /// Credited before the UAV's first decision: held for the step after
    /// it, so that every reward follows an action (the thesis's server
    /// counts them in the first move's reward).
    held: Vec<u32>,
    /// Simulated time of each UAV's last decision.
    last_decision: Vec<Option<f64>>,
    /// The turn-based form's actions so far in this step, in turn order.
    chosen: Vec<(usize, i64)>,
    /// Every step's actions since the reset: with the seed and the starts,
    /// the episode's recipe (a copy replays it, [`Env::restore`]).
    steps: Vec<Vec<(usize, i64)>>,
    /// Whose actions the last step dropped as illegal.
    dropped: Vec<bool>,
    /// Per UAV: decisions, the reward of the move in flight, the discount
    /// of the next finished move, the cumulative reward, the states decided
    /// in, the actions dropped.
    decisions: Vec<u64>,
    move_reward: Vec<u32>,
    discount_power: Vec<f64>,
    cumulative_reward: Vec<f64>,
    visited: Vec<std::collections::BTreeSet<u64>>,
    illegal: Vec<u64>,
}

/// How to make an environment's copy: the seeds to come and, mid-episode,
/// the episode's recipe. The engine is deterministic, so replaying the
/// recipe gives the same episode, bit for bit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Snapshot {
    /// The seed the next reset without one takes.
    pub next_seed: u64,
    /// What the steps did with illegal actions (their replay does the same).
    pub illegal_action: IllegalAction,
    /// The episode under way, if any.
    pub episode: Option<EpisodeRecipe>,
}

/// An episode as its seed, its start way-points and its actions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EpisodeRecipe {
    /// The reset's seed.
    pub seed: u64,
    /// Each UAV's start way-point, `[ix, iy, iz]`.
    pub starts: Vec<Vec<i64>>,
    /// Each step's `(uav, action)` pairs.
    pub steps: Vec<Vec<(usize, i64)>>,
    /// The turn-based form's actions in the step under way.
    pub chosen: Vec<(usize, i64)>,
}

/// The environment: a configuration, and the episode under way.
pub struct Env {
    config: Config,
    space: StateSpace,
    seed_label: String,
    next_seed: u64,
    episode: Option<Episode>,
    illegal_action: IllegalAction,
}

impl Env {
    /// The environment of `config`; `seed_label` is the name hashed into
    /// the seeds in place of an algorithm's ("q" gives the physics of the
    /// experiment's q episodes).
    pub fn new(config: Config, seed_label: &str) -> Self {
        let space = StateSpace::new(&config.world.grid, config.world.bubbles.len())
            .expect("a loaded configuration has a state space");
        Self {
            next_seed: config.seed,
            config,
            space,
            seed_label: seed_label.to_owned(),
            episode: None,
            illegal_action: IllegalAction::Raise,
        }
    }

    /// What a step does with an illegal action (from the next step on).
    pub fn set_illegal_action(&mut self, illegal_action: IllegalAction) {
        self.illegal_action = illegal_action;
    }

    /// What a step does with an illegal action.
    pub fn illegal_action(&self) -> IllegalAction {
        self.illegal_action
    }

    /// The configuration in force.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The state space.
    pub fn space(&self) -> &StateSpace {
        &self.space
    }

    /// The name hashed into the seeds.
    pub fn seed_label(&self) -> &str {
        &self.seed_label
    }

    /// UAVs (agents).
    pub fn uavs(&self) -> usize {
        self.config.experiment.uavs
    }

    fn episode(&self) -> Result<&Episode, EnvError> {
        self.episode.as_ref().ok_or_else(|| EnvError::ResetNeeded("call reset() before anything else".into()))
    }

    fn uav(&self, uav: usize) -> Result<(), EnvError> {
        let n = self.uavs();
        if uav < n {
            Ok(())
        } else {
            Err(EnvError::Invalid(format!("there is no uav_{uav}; the agents are uav_0 to uav_{}", n - 1)))
        }
    }

    fn starts(&self, starts: &[Vec<i64>]) -> Result<Vec<Cell>, EnvError> {
        let n = self.uavs();
        let grid = &self.config.world.grid;
        if starts.len() != n {
            return Err(EnvError::Invalid(format!(
                "options['starts'] has {} way-points; it needs one per UAV ({n})",
                starts.len()
            )));
        }
        let mut cells: Vec<Cell> = Vec::with_capacity(n);
        for (u, s) in starts.iter().enumerate() {
            let cell = match s[..] {
                [x, y, z] => {
                    let i = |v: i64| i32::try_from(v).unwrap_or(i32::MAX);
                    Some(Cell::new(i(x), i(y), i(z))).filter(|&c| grid.contains(c))
                }
                _ => None,
            };
            let [nx, ny, nz] = grid.size;
            let c = cell.ok_or_else(|| {
                EnvError::Invalid(format!(
                    "options['starts'][{u}] = {s:?} is not a way-point; give [ix, iy, iz] with 0 <= ix < {nx}, 0 <= iy < {ny}, 0 <= iz < {nz}"
                ))
            })?;
            if cells.contains(&c) {
                return Err(EnvError::Invalid(format!(
                    "options['starts'][{u}] = {s:?} is taken by an earlier UAV; starts must be distinct"
                )));
            }
            cells.push(c);
        }
        Ok(cells)
    }

    /// Starts an episode seeded with `seed` (else the next of the seeds
    /// that follow the last one given, the configuration's first), from
    /// `starts` (else a start set of the configuration drawn with the
    /// seed), and runs it to the first decision. Returns the seed.
    pub fn reset(&mut self, seed: Option<u64>, starts: Option<&[Vec<i64>]>) -> Result<u64, EnvError> {
        let starts = match starts {
            Some(s) => Some(self.starts(s)?),
            None => None,
        };
        let seed = seed.unwrap_or(self.next_seed);
        self.next_seed = splitmix64(seed);
        let starts = starts.unwrap_or_else(|| {
            let mut sets = self.config.start_sets();
            let mut draw = ChaCha8Rng::seed_from_u64(splitmix64(seed ^ 0x3_0000_0000));
            let i = draw.random_range(0..sets.len());
            sets.swap_remove(i)
        });
        let n = starts.len();
        let mut engine = Engine::external(&self.config, starts.clone(), &self.seed_label);
        let acting = engine.advance(&mut NoObserver);
        self.episode = Some(Episode {
            engine,
            seed,
            starts,
            acting,
            pops: vec![0; n],
            rewards: vec![0; n],
            held: vec![0; n],
            last_decision: vec![None; n],
            chosen: Vec::new(),
            steps: Vec::new(),
            dropped: vec![false; n],
            decisions: vec![0; n],
            move_reward: vec![0; n],
            discount_power: vec![1.0; n],
            cumulative_reward: vec![0.0; n],
            visited: vec![std::collections::BTreeSet::new(); n],
            illegal: vec![0; n],
        });
        Ok(seed)
    }

    /// Checks `action` for `uav`: an error names the agent and its legal
    /// moves. Fine for an agent that does not act (its action is ignored).
    pub fn check_action(&self, uav: usize, action: i64) -> Result<(), EnvError> {
        self.uav(uav)?;
        let e = self.episode()?;
        let protocol = e.engine.controller_protocol(uav);
        let Some(request) = protocol.decision_request() else { return Ok(()) };
        let from = request.state.waypoint;
        let legal = || moves_text(protocol.legal_moves(from));
        let mv = usize::try_from(action).ok().and_then(|a| Move::ALL.get(a)).ok_or_else(|| {
            EnvError::Invalid(format!(
                "uav_{uav}: action {action} is outside the action space Discrete(6) ({}); legal moves at way-point ({} {} {}): {}",
                moves_text(Move::ALL.into_iter()),
                from.ix,
                from.iy,
                from.iz,
                legal()
            ))
        })?;
        if protocol.legal_moves(from).any(|m| m == *mv) {
            Ok(())
        } else {
            Err(EnvError::Invalid(format!(
                "uav_{uav}: action {action} ({}) leaves the grid from way-point ({} {} {}); the action mask allows {}",
                mv.name(),
                from.ix,
                from.iy,
                from.iz,
                legal()
            )))
        }
    }

    /// One step of the parallel form: `actions` pairs UAV ids with
    /// actions; every acting UAV needs one, the others' are ignored. Runs
    /// until a decision is awaited or the episode ends.
    pub fn step(&mut self, actions: &[(usize, i64)]) -> Result<(), EnvError> {
        let e = self.episode()?;
        if e.engine.finished() {
            return Err(EnvError::ResetNeeded(format!(
                "the episode ended at t = {} s (truncated); call reset()",
                e.engine.time()
            )));
        }
        let mut dropped = vec![false; self.uavs()];
        for (k, &(u, a)) in actions.iter().enumerate() {
            self.uav(u)?;
            if actions[..k].iter().any(|&(v, _)| v == u) {
                return Err(EnvError::Invalid(format!(
                    "uav_{u} has two actions in one step; give each agent one"
                )));
            }
            match (self.check_action(u, a), self.illegal_action) {
                (Ok(()), _) => {}
                (Err(EnvError::Invalid(_)), IllegalAction::Drop) => dropped[u] = true,
                (Err(e), _) => return Err(e),
            }
        }
        for &u in &e.acting {
            if !actions.iter().any(|&(v, _)| v == u) {
                let protocol = e.engine.controller_protocol(u);
                let from = protocol.decision_request().expect("acting").state.waypoint;
                return Err(EnvError::Invalid(format!(
                    "uav_{u} acts this step and has no action; legal moves at way-point ({} {} {}): {}",
                    from.ix,
                    from.iy,
                    from.iz,
                    moves_text(protocol.legal_moves(from))
                )));
            }
        }
        let discount = self.config.agent.reward_discount;
        let e = self.episode.as_mut().expect("checked");
        for &(u, a) in actions {
            if dropped[u] {
                e.illegal[u] += 1;
                continue;
            }
            if let Some(r) = e.engine.controller_protocol(u).decision_request() {
                let (t, state_index) = (r.t, r.state_index);
                let mv = Move::ALL[usize::try_from(a).expect("checked")];
                e.engine.decide(u, mv).map_err(EnvError::Invalid)?;
                e.last_decision[u] = Some(t);
                // The move before this decision has ended: its reward is
                // the cumulative reward's next term.
                if e.decisions[u] > 0 {
                    e.cumulative_reward[u] += e.discount_power[u] * f64::from(e.move_reward[u]);
                    e.discount_power[u] *= discount;
                }
                e.move_reward[u] = 0;
                e.decisions[u] += 1;
                e.visited[u].insert(state_index);
            }
        }
        e.chosen.clear();
        e.steps.push(actions.to_vec());
        e.dropped = dropped;
        e.acting = e.engine.advance(&mut NoObserver);
        let pops = e.engine.server().core().pops();
        for (u, r) in e.rewards.iter_mut().enumerate() {
            let credited = pops[u] - e.pops[u];
            if e.last_decision[u].is_some() {
                *r = credited + std::mem::take(&mut e.held[u]);
            } else {
                *r = 0;
                e.held[u] += credited;
            }
        }
        e.pops.copy_from_slice(pops);
        for (m, r) in e.move_reward.iter_mut().zip(&e.rewards) {
            *m += r;
        }
        Ok(())
    }

    /// Whose actions the last step dropped as illegal
    /// ([`IllegalAction::Drop`]).
    pub fn dropped(&self) -> Result<&[bool], EnvError> {
        Ok(&self.episode()?.dropped)
    }

    /// Each agent's episode so far ([`AgentStats`]).
    pub fn stats(&self) -> Result<Vec<AgentStats>, EnvError> {
        let e = self.episode()?;
        let pops = e.engine.server().core().pops();
        Ok((0..self.uavs())
            .map(|u| AgentStats {
                pops: pops[u],
                cumulative_reward: e.cumulative_reward[u],
                states_visited: e.visited[u].len(),
                decisions: e.decisions[u],
                illegal_actions: e.illegal[u],
            })
            .collect())
    }

    /// The turn-based form: the UAV whose action is awaited now, the
    /// first acting UAV in id order that has not acted in this step;
    /// `None` once the episode is over.
    pub fn select(&self) -> Result<Option<usize>, EnvError> {
        let e = self.episode()?;
        if e.engine.finished() {
            return Ok(None);
        }
        Ok(e.acting.iter().copied().find(|u| !e.chosen.iter().any(|&(v, _)| v == *u)))
    }

    /// The turn-based form: `action` for the selected UAV, checked at
    /// once. When every acting UAV has acted, the step runs and `true` is
    /// returned; until then `false`.
    pub fn act(&mut self, action: i64) -> Result<bool, EnvError> {
        let Some(uav) = self.select()? else {
            return Err(EnvError::ResetNeeded("the episode is over; call reset()".into()));
        };
        self.check_action(uav, action)?;
        let e = self.episode.as_mut().expect("selected");
        e.chosen.push((uav, action));
        if self.select()?.is_some() {
            return Ok(false);
        }
        let chosen = std::mem::take(&mut self.episode.as_mut().expect("selected").chosen);
        self.step(&chosen)?;
        Ok(true)
    }

    /// The UAVs whose decisions are awaited, in id order.
    pub fn acting(&self) -> Result<&[usize], EnvError> {
        Ok(&self.episode()?.acting)
    }

    /// Simulated time, s.
    pub fn time(&self) -> Result<f64, EnvError> {
        Ok(self.episode()?.engine.time())
    }

    /// Whether the episode has run its duration (truncation).
    pub fn finished(&self) -> Result<bool, EnvError> {
        Ok(self.episode()?.engine.finished())
    }

    /// Bubbles credited to each UAV in the last step; those credited
    /// before a UAV's first decision (at t = 0) come in the step after it.
    pub fn rewards(&self) -> Result<&[u32], EnvError> {
        Ok(&self.episode()?.rewards)
    }

    /// Bubbles credited to each UAV so far.
    pub fn pops(&self) -> Result<&[u32], EnvError> {
        Ok(self.episode()?.engine.server().core().pops())
    }

    /// Collision events so far.
    pub fn collisions(&self) -> Result<u64, EnvError> {
        let c = self.episode()?.engine.server().core().world().uav_collisions();
        Ok(c.iter().map(|&c| u64::from(c)).sum::<u64>() / 2)
    }

    /// Simulated time since `uav`'s last decision (since t = 0 before its
    /// first): the step's duration for the discount `gamma ** tau`.
    pub fn tau(&self, uav: usize) -> Result<f64, EnvError> {
        self.uav(uav)?;
        let e = self.episode()?;
        Ok(e.engine.time() - e.last_decision[uav].unwrap_or(0.0))
    }

    /// `uav`'s observation. For an acting UAV, the state its decision is
    /// made in; for the others, their latest.
    pub fn observe(&self, uav: usize) -> Result<Observation, EnvError> {
        self.uav(uav)?;
        let e = self.episode()?;
        let protocol = e.engine.controller_protocol(uav);
        let (state, state_index) = match protocol.decision_request() {
            Some(r) => (r.state.clone(), r.state_index),
            None => {
                let update =
                    e.engine.server().state_update(uav).expect("every UAV's state is published at t = 0");
                (self.space.state(update.state_index), update.state_index)
            }
        };
        let mut action_mask = vec![0i8; Move::ALL.len()];
        for m in protocol.legal_moves(state.waypoint) {
            action_mask[m.index()] = 1;
        }
        Ok(Observation { fields: fields(&state), state_index, action_mask })
    }

    /// What `uav`'s planner knows of every other UAV.
    pub fn others(&self, uav: usize) -> Result<Vec<OtherUav>, EnvError> {
        self.uav(uav)?;
        let e = self.episode()?;
        Ok(match e.engine.controller_protocol(uav).decision_request() {
            Some(r) => r.others.clone(),
            None => e.engine.server().core().others(uav, e.engine.physics().positions()),
        })
    }

    /// The whole world as numbers, within [`Env::state_bounds`]: per UAV
    /// its position x, y, z (metres); per bubble
    /// whether it is in the world (1) or popped (0), and its relapse timer
    /// (seconds until it may come back, 0 once it may); last the simulated
    /// time.
    pub fn state(&self) -> Result<Vec<f64>, EnvError> {
        let e = self.episode()?;
        let capacity = 3 * self.uavs() + 2 * self.config.world.bubbles.len() + 1;
        let t = e.engine.time();
        let world = e.engine.server().core().world();
        let relapse = world.config().relapse_time_s;
        let mut v = Vec::with_capacity(capacity);
        for p in e.engine.physics().positions() {
            v.extend([p.x, p.y, p.z]);
        }
        for b in world.bubbles() {
            let timer = match (b.available, b.popped_at) {
                (false, Some(at)) => (relapse - (t - at)).max(0.0),
                _ => 0.0,
            };
            v.extend([if b.available { 1.0 } else { 0.0 }, timer]);
        }
        v.push(t);
        Ok(v)
    }

    /// The bounds of [`Env::state`], (low, high): positions within two
    /// way-point spacings of the grid, timers up to the relapse time, time
    /// up to the episode's duration and one tick more.
    pub fn state_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let c = &self.config;
        let grid = &c.world.grid;
        let margin = 2.0 * grid.spacing;
        let (mut low, mut high) = (Vec::new(), Vec::new());
        for _ in 0..self.uavs() {
            for axis in 0..3 {
                let extent = f64::from(grid.size[axis].saturating_sub(1)) * grid.spacing;
                low.push(grid.origin[axis] - margin);
                high.push(grid.origin[axis] + extent + margin);
            }
        }
        for _ in &c.world.bubbles {
            low.extend([0.0, 0.0]);
            high.extend([1.0, c.world.relapse_time_s]);
        }
        low.push(0.0);
        high.push(c.duration_s + c.physics.dt);
        (low, high)
    }

    /// The recipe of a copy of this environment.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            next_seed: self.next_seed,
            illegal_action: self.illegal_action,
            episode: self.episode.as_ref().map(|e| EpisodeRecipe {
                seed: e.seed,
                starts: e
                    .starts
                    .iter()
                    .map(|c| vec![i64::from(c.ix), i64::from(c.iy), i64::from(c.iz)])
                    .collect(),
                steps: e.steps.clone(),
                chosen: e.chosen.clone(),
            }),
        }
    }

    /// Makes this environment (of the same configuration and seed label)
    /// the copy `snapshot` describes, replaying its episode.
    pub fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        self.episode = None;
        self.illegal_action = snapshot.illegal_action;
        if let Some(r) = &snapshot.episode {
            self.reset(Some(r.seed), Some(&r.starts))?;
            for step in &r.steps {
                self.step(step)?;
            }
            let e = self.episode.as_mut().expect("reset");
            e.chosen.clone_from(&r.chosen);
        }
        self.next_seed = snapshot.next_seed;
        Ok(())
    }

    /// The episode's seed.
    pub fn episode_seed(&self) -> Result<u64, EnvError> {
        Ok(self.episode()?.seed)
    }

    /// The episode's start way-points.
    pub fn episode_starts(&self) -> Result<&[Cell], EnvError> {
        Ok(&self.episode()?.starts)
    }

    /// The seed of `uav`'s agent stream in this episode, derived as the
    /// experiment derives it (with the seed label for the algorithm).
    pub fn agent_seed(&self, uav: usize) -> Result<u64, EnvError> {
        self.uav(uav)?;
        let e = self.episode()?;
        let grid = &self.config.world.grid;
        Ok(stream_seed_labelled(e.seed, &self.seed_label, grid, &e.starts, Component::Agent(uav)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(duration_s: f64) -> Env {
        let config = Config::load(None, &[format!("duration_s={duration_s}")]).expect("the embedded world");
        Env::new(config, "external")
    }

    /// A legal action for every acting UAV, drawn with `rng`.
    fn legal_actions(env: &Env, rng: &mut ChaCha8Rng) -> Vec<(usize, i64)> {
        env.acting().unwrap().iter().map(|&u| (u, legal(env, u, rng))).collect()
    }

    /// A legal action for `uav` from its mask, drawn with `rng`.
    fn legal(env: &Env, uav: usize, rng: &mut ChaCha8Rng) -> i64 {
        let mask = env.observe(uav).unwrap().action_mask;
        let legal: Vec<i64> = (0..mask.len() as i64).filter(|&a| mask[a as usize] == 1).collect();
        legal[rng.random_range(0..legal.len())]
    }

    /// A step as the determinism test compares it: time's bits, the acting
    /// UAVs, the rewards and every observation.
    type Step = (u64, Vec<usize>, Vec<u32>, Vec<Observation>);

    /// An episode of random legal moves in the parallel form, step by step.
    fn parallel_run(seed: u64) -> Vec<Step> {
        let mut e = env(30.0);
        e.reset(Some(seed), None).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut steps = Vec::new();
        while !e.finished().unwrap() {
            let actions = legal_actions(&e, &mut rng);
            e.step(&actions).unwrap();
            let observations = (0..e.uavs()).map(|u| e.observe(u).unwrap()).collect();
            steps.push((
                e.time().unwrap().to_bits(),
                e.acting().unwrap().to_vec(),
                e.rewards().unwrap().to_vec(),
                observations,
            ));
        }
        steps
    }

    #[test]
    fn a_restored_snapshot_continues_bit_for_bit() {
        let mut a = env(30.0);
        a.reset(Some(11), None).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..5 {
            let actions = legal_actions(&a, &mut rng);
            a.step(&actions).unwrap();
        }
        let mut b = env(30.0);
        b.set_illegal_action(IllegalAction::Drop);
        b.restore(&a.snapshot()).unwrap();
        assert_eq!(b.illegal_action(), IllegalAction::Raise, "the snapshot's mode");
        assert_eq!(b.snapshot(), a.snapshot());
        while !a.finished().unwrap() {
            let actions = legal_actions(&a, &mut rng);
            a.step(&actions).unwrap();
            b.step(&actions).unwrap();
            assert_eq!(a.time().unwrap().to_bits(), b.time().unwrap().to_bits());
            assert_eq!(a.rewards().unwrap(), b.rewards().unwrap());
            assert_eq!(a.state().unwrap(), b.state().unwrap());
        }
        assert_eq!(a.reset(None, None).unwrap(), b.reset(None, None).unwrap());
    }

    #[test]
    fn the_state_is_the_whole_world_within_its_bounds() {
        let mut e = env(30.0);
        e.reset(Some(2), None).unwrap();
        let (low, high) = e.state_bounds();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut popped = false;
        while !e.finished().unwrap() {
            let state = e.state().unwrap();
            assert_eq!(state.len(), 3 * e.uavs() + 2 * 3 + 1);
            assert!(state.iter().zip(low.iter().zip(&high)).all(|(x, (lo, hi))| lo <= x && x <= hi));
            popped |= state[6..12].chunks(2).any(|b| b[0] == 0.0 && b[1] > 0.0);
            let actions = legal_actions(&e, &mut rng);
            e.step(&actions).unwrap();
        }
        assert!(popped, "a popped bubble shows with its relapse timer");
    }

    #[test]
    fn a_dropped_illegal_action_asks_the_agent_again_at_the_same_time() {
        let mut e = env(30.0);
        e.set_illegal_action(IllegalAction::Drop);
        e.reset(Some(1), Some(&[vec![0, 0, 0], vec![1, 1, 1]])).unwrap();
        let left = Move::ALL.iter().position(|m| m.name() == "move_left").unwrap() as i64;
        let before = e.observe(0).unwrap();
        e.step(&[(0, left)]).unwrap();
        assert_eq!(e.dropped().unwrap(), &[true, false]);
        assert_eq!(e.time().unwrap(), 0.0);
        assert_eq!(e.acting().unwrap(), &[0]);
        assert_eq!(e.observe(0).unwrap(), before);
        e.step(&[(0, 99)]).unwrap();
        assert_eq!(e.stats().unwrap()[0].illegal_actions, 2);
        assert!(matches!(e.step(&[(5, 0)]), Err(EnvError::Invalid(_))), "an unknown agent is still refused");
        assert!(matches!(e.step(&[(0, 1), (0, 1)]), Err(EnvError::Invalid(_))), "two actions of one agent");
        let right = Move::ALL.iter().position(|m| m.name() == "move_right").unwrap() as i64;
        e.step(&[(0, right)]).unwrap();
        assert_eq!(e.dropped().unwrap(), &[false, false]);
        assert_eq!(e.stats().unwrap()[0].decisions, 1);
    }

    #[test]
    fn the_stats_add_up_over_an_episode() {
        let mut e = env(60.0);
        e.reset(Some(6), None).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut decided = vec![0u64; e.uavs()];
        while !e.finished().unwrap() {
            let actions = legal_actions(&e, &mut rng);
            for &(u, _) in &actions {
                decided[u] += 1;
            }
            e.step(&actions).unwrap();
        }
        let stats = e.stats().unwrap();
        for (u, s) in stats.iter().enumerate() {
            assert_eq!(s.decisions, decided[u]);
            assert_eq!(s.pops, e.pops().unwrap()[u]);
            assert!(s.states_visited >= 1 && s.states_visited as u64 <= s.decisions);
            assert!(s.cumulative_reward >= 0.0 && s.cumulative_reward <= f64::from(s.pops));
        }
    }

    #[test]
    fn before_reset_every_call_asks_for_one() {
        let mut e = env(30.0);
        assert!(matches!(e.step(&[(0, 0)]), Err(EnvError::ResetNeeded(_))));
        assert!(matches!(e.observe(0), Err(EnvError::ResetNeeded(_))));
        assert!(matches!(e.act(0), Err(EnvError::ResetNeeded(_))));
    }

    #[test]
    fn every_uav_decides_at_the_start_and_masks_keep_it_on_the_grid() {
        let mut e = env(30.0);
        e.reset(Some(1), Some(&[vec![0, 0, 0], vec![1, 1, 1]])).unwrap();
        // UAV 0 decides first; UAV 1 decides knowing UAV 0's move target.
        assert_eq!(e.acting().unwrap(), &[0]);
        let corner = e.observe(0).unwrap();
        assert_eq!(&corner.fields[..3], &[0, 0, 0]);
        // move_left, move_backward and move_down leave the grid at (0 0 0).
        let allowed: Vec<&str> =
            Move::ALL.iter().filter(|m| corner.action_mask[m.index()] == 1).map(|m| m.name()).collect();
        assert_eq!(allowed, ["move_right", "move_forward", "move_up"]);
        assert_eq!(e.space().index(&e.space().state(corner.state_index)), corner.state_index);
    }

    #[test]
    fn bad_actions_and_starts_are_refused_with_the_agent_named() {
        let mut e = env(30.0);
        let refused = |r: Result<u64, EnvError>| match r {
            Err(EnvError::Invalid(m)) => m,
            other => panic!("{other:?}"),
        };
        assert!(refused(e.reset(None, Some(&[vec![0, 0, 0], vec![0, 0, 0]]))).contains("distinct"));
        assert!(
            refused(e.reset(None, Some(&[vec![0, 0, 99], vec![0, 0, 0]]))).contains("options['starts'][0]")
        );
        assert!(refused(e.reset(None, Some(&[vec![0, 0, 0]]))).contains("one per UAV"));
        e.reset(Some(1), Some(&[vec![0, 0, 0], vec![1, 1, 1]])).unwrap();
        let invalid = |r: Result<(), EnvError>| match r {
            Err(EnvError::Invalid(m)) => m,
            other => panic!("{other:?}"),
        };
        let left = Move::ALL.iter().position(|m| m.name() == "move_left").unwrap() as i64;
        let message = invalid(e.step(&[(0, left)]));
        assert!(message.contains(&format!("uav_0: action {left} (move_left) leaves the grid")), "{message}");
        assert!(invalid(e.step(&[(0, 7)])).contains("outside the action space"));
        assert!(invalid(e.step(&[(1, 0)])).contains("uav_0 acts this step and has no action"));
        assert!(invalid(e.step(&[(2, 0)])).contains("there is no uav_2"));
        // Refused calls change nothing: the episode is still at its start.
        assert_eq!(e.time().unwrap(), 0.0);
        assert_eq!(e.acting().unwrap(), &[0]);
    }

    #[test]
    fn an_episode_is_truncated_at_its_duration_and_its_rewards_are_its_pops() {
        let mut e = env(30.0);
        e.reset(Some(3), None).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut rewards = vec![0u32; e.uavs()];
        let mut steps = 0;
        while !e.finished().unwrap() {
            let actions = legal_actions(&e, &mut rng);
            assert!(!actions.is_empty(), "a step that is not the last awaits a decision");
            e.step(&actions).unwrap();
            for (u, r) in e.rewards().unwrap().iter().enumerate() {
                rewards[u] += r;
            }
            for u in 0..e.uavs() {
                assert!(e.tau(u).unwrap() >= 0.0);
            }
            steps += 1;
        }
        assert!(e.time().unwrap() >= 30.0);
        assert!(steps >= 10, "{steps} steps in 30 s");
        assert_eq!(rewards, e.pops().unwrap(), "every pop is some step's reward");
        assert!(matches!(e.step(&[]), Err(EnvError::ResetNeeded(_))));
        assert_eq!(e.select().unwrap(), None);
    }

    #[test]
    fn the_same_seed_gives_the_same_episode_bit_for_bit() {
        assert_eq!(parallel_run(5), parallel_run(5));
        assert_ne!(parallel_run(5), parallel_run(6));
    }

    #[test]
    fn seeds_follow_on_from_the_last_one_given() {
        let mut a = env(30.0);
        let mut b = env(30.0);
        let first = a.reset(Some(9), None).unwrap();
        let next = a.reset(None, None).unwrap();
        assert_eq!(first, 9);
        assert_eq!(next, splitmix64(9));
        b.reset(Some(next), None).unwrap();
        assert_eq!(a.episode_starts().unwrap(), b.episode_starts().unwrap());
        assert_eq!(a.agent_seed(0).unwrap(), b.agent_seed(0).unwrap());
        // A refused reset does not move the seeds on.
        assert!(a.reset(None, Some(&[vec![0, 0, 0]])).is_err());
        assert_eq!(a.reset(None, None).unwrap(), splitmix64(next));
    }

    #[test]
    fn the_turn_based_form_is_the_parallel_form_one_agent_at_a_time() {
        let mut turns = env(30.0);
        let mut parallel = env(30.0);
        turns.reset(Some(4), None).unwrap();
        parallel.reset(Some(4), None).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        while let Some(first) = turns.select().unwrap() {
            let acting = parallel.acting().unwrap().to_vec();
            assert_eq!(first, acting[0]);
            let actions: Vec<(usize, i64)> =
                acting.iter().map(|&u| (u, legal(&parallel, u, &mut rng))).collect();
            for (k, &(u, a)) in actions.iter().enumerate() {
                assert_eq!(turns.select().unwrap(), Some(u), "turns go in id order");
                let ran = turns.act(a).unwrap();
                assert_eq!(ran, k + 1 == actions.len(), "the world runs when the last acting UAV has acted");
            }
            parallel.step(&actions).unwrap();
            assert_eq!(turns.time().unwrap().to_bits(), parallel.time().unwrap().to_bits());
            assert_eq!(turns.rewards().unwrap(), parallel.rewards().unwrap());
            for u in 0..turns.uavs() {
                assert_eq!(turns.observe(u).unwrap(), parallel.observe(u).unwrap());
            }
        }
        assert!(parallel.finished().unwrap());
        // A refused action leaves the turn where it was.
        turns.reset(Some(4), Some(&[vec![0, 0, 0], vec![1, 1, 1]])).unwrap();
        let left = Move::ALL.iter().position(|m| m.name() == "move_left").unwrap() as i64;
        assert!(turns.act(left).is_err());
        assert_eq!(turns.select().unwrap(), Some(0));
    }
}
