//! The UAV controller's logic, without ROS: Algorithm 1 (Q-learning),
//! Algorithm 2 (Q-learning with planning) and the two baselines, over one
//! state dictionary. The in-process engine calls it directly; the
//! `uav_controller` node wraps it in topics and action calls.

use perpetua_world::{Cell, Grid, Move, OtherUav, StateSpace, TimeReward, UavState, WorldConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::planner_domain::{self, PlanningFacts};
use crate::state_dictionary::StateDictionary;

/// How the controller chooses its actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Algorithm 1: eps-greedy Q-learning with a decaying eps.
    Q,
    /// Algorithm 2: random below eps, optimal below kappa, else the planner.
    QHtn,
    /// Baseline: always a random move.
    Random,
    /// Baseline: always the planner's first move (optimal when no plan).
    HtnOnly,
}

impl Algorithm {
    /// All algorithms, in the experiment's order.
    pub const ALL: [Algorithm; 4] = [Algorithm::Q, Algorithm::QHtn, Algorithm::Random, Algorithm::HtnOnly];

    /// The name used on the command line, in files and in messages.
    pub const fn name(self) -> &'static str {
        match self {
            Algorithm::Q => "q",
            Algorithm::QHtn => "q_htn",
            Algorithm::Random => "random",
            Algorithm::HtnOnly => "htn_only",
        }
    }

    /// The algorithm of a name.
    pub fn from_name(name: &str) -> Result<Self, String> {
        Algorithm::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(|| format!("unknown algorithm '{name}'; allowed: q, q_htn, random, htn_only"))
    }
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a decision's action came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionSource {
    /// A random action of the pruned list.
    Random,
    /// The state dictionary's optimal action.
    Optimal,
    /// The first action of the HTN planner's plan.
    Planner,
}

impl ActionSource {
    /// The name used in messages and files.
    pub const fn name(self) -> &'static str {
        match self {
            ActionSource::Random => "random",
            ActionSource::Optimal => "optimal",
            ActionSource::Planner => "planner",
        }
    }
}

/// The learning constants (docs/learning.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentParams {
    /// Learning rate.
    pub alpha: f64,
    /// Discount factor of the Q update.
    pub gamma: f64,
    /// d of the cumulative reward R = sum d^k r_k.
    pub reward_discount: f64,
    /// Algorithm 1: eps at t = 0.
    pub eps_0: f64,
    /// Algorithm 1: the floor of eps.
    pub eps_min: f64,
    /// Algorithm 1: the decay time of eps, simulated seconds.
    pub eps_tau_s: f64,
    /// Algorithm 2: eps (constant).
    pub q_htn_eps: f64,
    /// Algorithm 2: kappa (constant); the planner is asked when r >= kappa.
    pub q_htn_kappa: f64,
    /// Most moves in a foraging plan.
    pub planner_horizon: u32,
}

impl AgentParams {
    /// The thesis's values (docs/learning.md), for tests; users get them
    /// from the embedded configuration file.
    pub const fn thesis() -> Self {
        Self {
            alpha: 0.1,
            gamma: 0.95,
            reward_discount: 0.95,
            eps_0: 1.0,
            eps_min: 0.05,
            eps_tau_s: 60.0,
            q_htn_eps: 0.1,
            q_htn_kappa: 0.3,
            planner_horizon: 4,
        }
    }

    /// Algorithm 1's exploration factor at simulated time `t`.
    pub fn decaying_eps(&self, t: f64) -> f64 {
        (self.eps_0 * (-t / self.eps_tau_s).exp()).max(self.eps_min)
    }
}

/// One decision.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// The move to execute.
    pub mv: Move,
    /// Where it came from.
    pub source: ActionSource,
    /// The exploration factor in force.
    pub eps: f64,
    /// Whether the planner was asked and found no plan.
    pub no_plan: bool,
}

/// How many actions came from where.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceCounts {
    /// Random actions.
    pub random: u64,
    /// Optimal actions (including the planner's fallbacks).
    pub optimal: u64,
    /// Planner actions.
    pub planner: u64,
    /// Times the planner was asked and found no plan.
    pub no_plan: u64,
}

/// The learning telemetry of one controller (docs/graph.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// The last decision's eps.
    pub eps: f64,
    /// The last decision.
    pub last: Option<Decision>,
    /// The last finished move's reward.
    pub reward: u32,
    /// R = sum over finished moves k of d^k r_k.
    pub cumulative_reward: f64,
    /// Undiscounted sum of finished moves' rewards.
    pub rewards: u64,
    /// Entries in the state dictionary.
    pub states_visited: usize,
    /// Decisions made.
    pub decisions: u64,
    /// Moves finished (learned from).
    pub moves_finished: u64,
    /// Where the actions came from.
    pub sources: SourceCounts,
}

/// A decision awaiting its move's result: the state and move to learn
/// about, and what the decision changed, so that a goal that never ran
/// leaves no trace (the same draws are made again when it is retried).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Pending {
    state: u64,
    mv: Move,
    rng_before: ChaCha8Rng,
    telemetry_before: Telemetry,
    new_state: bool,
}

/// A UAV's agent: its algorithm, state dictionary and random stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Controller {
    uav: usize,
    algorithm: Algorithm,
    params: AgentParams,
    grid: Grid,
    bubble_cells: Vec<Cell>,
    dictionary: StateDictionary,
    rng: ChaCha8Rng,
    /// The decision awaiting its move's result, and how to undo it.
    pending: Option<Pending>,
    telemetry: Telemetry,
    discount_power: f64,
}

impl Controller {
    /// A controller with an empty state dictionary; `seed` seeds its
    /// ChaCha8 stream, from which every one of its random choices is drawn.
    pub fn new(
        uav: usize,
        algorithm: Algorithm,
        params: AgentParams,
        world: &WorldConfig,
        seed: u64,
    ) -> Self {
        let grid = world.grid.clone();
        let space =
            StateSpace::new(&grid, world.bubbles.len()).expect("state space checked by the config loader");
        let bubble_cells = world.bubbles.iter().map(|b| grid.nearest_cell(&b.position.into())).collect();
        Self {
            uav,
            algorithm,
            params,
            dictionary: StateDictionary::new(grid.clone(), space),
            grid,
            bubble_cells,
            rng: ChaCha8Rng::seed_from_u64(seed),
            pending: None,
            telemetry: Telemetry {
                eps: 0.0,
                last: None,
                reward: 0,
                cumulative_reward: 0.0,
                rewards: 0,
                states_visited: 0,
                decisions: 0,
                moves_finished: 0,
                sources: SourceCounts::default(),
            },
            discount_power: 1.0,
        }
    }

    /// This controller's UAV.
    pub fn uav(&self) -> usize {
        self.uav
    }

    /// Its algorithm.
    pub fn algorithm(&self) -> Algorithm {
        self.algorithm
    }

    /// Its state dictionary.
    pub fn dictionary(&self) -> &StateDictionary {
        &self.dictionary
    }

    /// Its telemetry so far.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// Whether a decision awaits its move's result.
    pub fn awaiting_result(&self) -> bool {
        self.pending.is_some()
    }

    /// The planner's facts for this UAV in `state`.
    pub fn planning_facts(&self, state: &UavState, others: &[OtherUav]) -> PlanningFacts {
        PlanningFacts {
            grid: self.grid.clone(),
            bubbles: self.bubble_cells.clone(),
            available: state.time_rewards.iter().map(|t| *t == TimeReward::Available).collect(),
            others: others.to_vec(),
            horizon: self.params.planner_horizon,
        }
    }

    /// Decides the next move in `state` at simulated time `t`; `others`
    /// is what the planner knows of the other UAVs.
    pub fn decide(&mut self, t: f64, state: &UavState, others: &[OtherUav]) -> Decision {
        let p = self.params;
        let rng_before = self.rng.clone();
        let telemetry_before = self.telemetry;
        let new_state = !self.dictionary.contains(self.dictionary.index(state));
        let (s, values) = self.dictionary.visit(state);
        let values = *values;
        let r: f64 = self.rng.random();
        let (eps, planner_threshold) = match self.algorithm {
            Algorithm::Q => (p.decaying_eps(t), f64::INFINITY),
            Algorithm::QHtn => (p.q_htn_eps, p.q_htn_kappa),
            Algorithm::Random => (1.0, f64::INFINITY),
            Algorithm::HtnOnly => (0.0, 0.0),
        };
        let mut no_plan = false;
        let (mv, source) = if r < eps {
            (values.random(&mut self.rng), ActionSource::Random)
        } else if r < planner_threshold {
            (values.optimal(&mut self.rng), ActionSource::Optimal)
        } else {
            let facts = self.planning_facts(state, others);
            match planner_domain::plan(self.uav, state.waypoint, facts) {
                Some(plan) if !plan.is_empty() => (Some(plan[0]), ActionSource::Planner),
                _ => {
                    no_plan = true;
                    (values.optimal(&mut self.rng), ActionSource::Optimal)
                }
            }
        };
        let mv = mv.expect("the config loader refuses grids with a way-point that has no move");
        let decision = Decision { mv, source, eps, no_plan };
        let tel = &mut self.telemetry;
        match source {
            ActionSource::Random => tel.sources.random += 1,
            ActionSource::Optimal => tel.sources.optimal += 1,
            ActionSource::Planner => tel.sources.planner += 1,
        }
        tel.sources.no_plan += u64::from(no_plan);
        tel.eps = eps;
        tel.last = Some(decision);
        tel.decisions += 1;
        tel.states_visited = self.dictionary.len();
        self.pending = Some(Pending { state: s, mv, rng_before, telemetry_before, new_state });
        decision
    }

    /// Undoes the pending decision: its move was never executed (the goal
    /// was refused or lost). The random stream, the counters and the state
    /// dictionary are as before it, so the next decision draws what this
    /// one drew.
    pub fn abandon(&mut self) {
        if let Some(p) = self.pending.take() {
            self.rng = p.rng_before;
            self.telemetry = p.telemetry_before;
            if p.new_state {
                self.dictionary.forget(p.state);
            }
        }
    }

    /// Learns from the result of the pending decision's move: the Q update
    /// and the cumulative reward. Returns the new Q(s, a), or `None` when no
    /// decision was pending (a result this controller did not ask for).
    pub fn learn(&mut self, reward: u32, reached: &UavState) -> Option<f64> {
        let Pending { state: s, mv: a, .. } = self.pending.take()?;
        let p = self.params;
        let q = self.dictionary.update(s, a, f64::from(reward), reached, p.alpha, p.gamma);
        let tel = &mut self.telemetry;
        tel.cumulative_reward += self.discount_power * f64::from(reward);
        self.discount_power *= p.reward_discount;
        tel.reward = reward;
        tel.rewards += u64::from(reward);
        tel.moves_finished += 1;
        tel.states_visited = self.dictionary.len();
        Some(q)
    }
}

#[cfg(test)]
mod tests;
