//! How many pops any policy could collect in the configured world: an upper
//! bound from a model that says what it assumes (`perpetua limit`).
//!
//! The model, per UAV (the "hop model"):
//! - A UAV flies the thesis's actions: back-to-back moves between adjacent
//!   way-points. No move is shorter than the shortest move measured in this
//!   physics, less one tick. The measurement is a random walk of
//!   [`MEASURED_HOPS`] moves, noise included, each starting where the last
//!   one ended.
//! - During a move the UAV is on the straight segment between the two
//!   way-points. It can pop a bubble when the segment comes closer than r to
//!   it. Each pop is counted as early as possible, at the move's start. The
//!   noise's pops from a neighbouring way-point (a few percent at r = 0.98)
//!   are outside the model.
//! - Time is counted in units of a quarter of the shortest move. A move
//!   may take longer than the shortest (noise, timeouts). A move of more
//!   than s - 1 units and at most s advances the relapse clocks by s units
//!   and is charged s - 1. The rounding never favours the world; it costs
//!   the bound at most a unit per move within a relapse time (nothing in
//!   the thesis's world, where no two bubbles are neighbours).
//! - A popped bubble relapses once its clock reaches the relapse time and
//!   the UAV is at least r from it. On the move that popped it, the UAV must
//!   end that far away; on a later move it may be that far anywhere along
//!   the way. Other UAVs never hold it back.
//! - Pops are optional: the UAV may pass a bubble without popping it.
//! - Each UAV has the bubbles to itself, so the UAVs' bounds add up.
//!   Separately, no bubble pops more often than once per relapse time (the
//!   laws alone).
//!
//! Each relaxation lets the model collect at least as much as the world
//! lets any policy collect along the same moves. So the model's best
//! long-run rate is an upper bound on every algorithm's pops per second. A
//! model state is the UAV's way-point and each bubble's relapse clock. The
//! model is deterministic, and dynamic programming over time units gives
//! its best rate, the most pops it can make in a given time, and its best
//! discounted reward (a bound on the cumulative reward).

use nalgebra::Point3;
use perpetua_physics::PhysicsSim;
use perpetua_world::Cell;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::Config;

/// Moves of the random walk that measures the move times.
pub const MEASURED_HOPS: usize = 2000;

/// Most model states (per UAV) the bound is computed for.
pub const MAX_STATES: usize = 200_000;

/// Time units per shortest move.
pub const UNITS_PER_HOP: u32 = 4;

/// The move times the physics gives, from a random walk of one UAV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HopTimes {
    /// Moves completed.
    pub hops: usize,
    /// Moves that timed out.
    pub failed: usize,
    /// The shortest, s.
    pub shortest_s: f64,
    /// The mean, s.
    pub mean_s: f64,
}

/// Measures the physics' move times: a UAV's random walk over the grid,
/// each move starting where the last ended, as the action server judges
/// them (within the way-point tolerance, or failed after the timeout).
pub fn measure_hops(config: &Config, hops: usize) -> HopTimes {
    let grid = &config.world.grid;
    let p = config.physics;
    // Fixed streams of their own ("limit" in ASCII), so the bound does not
    // depend on the experiment's seed.
    let mut walk = ChaCha8Rng::seed_from_u64(0x6c_69_6d_69_74);
    let mut cell = grid.cells().next().expect("a grid has a cell");
    let mut sim = PhysicsSim::new(p, &[grid.position(cell)], &[0x6c_69_6d_69_74 + 1]);
    let (mut done, mut failed, mut shortest, mut total) = (0, 0, f64::INFINITY, 0.0);
    let max_ticks = (p.move_timeout_s / p.dt).ceil() as u64 + 1;
    while done + failed < hops {
        let moves: Vec<_> = grid.pruned_moves(cell).collect();
        if moves.is_empty() {
            break;
        }
        let next = cell.step(moves[walk.random_range(0..moves.len())]);
        let target = grid.position(next);
        sim.set_setpoint(0, target);
        let start = sim.tick();
        loop {
            sim.step();
            let ticks = sim.tick() - start;
            if (target - sim.positions()[0]).norm() <= p.waypoint_tolerance {
                let s = ticks as f64 * p.dt;
                shortest = shortest.min(s);
                total += s;
                done += 1;
                break;
            }
            if ticks >= max_ticks {
                failed += 1;
                break;
            }
        }
        cell = next;
    }
    HopTimes { hops: done, failed, shortest_s: shortest, mean_s: total / done.max(1) as f64 }
}

/// The bound and what it rests on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Limit {
    /// The measured move times.
    pub hop_times: HopTimes,
    /// The shortest move of the model: the shortest measured less one tick, s.
    pub hop_s: f64,
    /// The model's unit of time, s.
    pub unit_s: f64,
    /// The relapse time in units (rounded up).
    pub relapse_units: u32,
    /// Bubbles that some move passes closer than r.
    pub bubbles_in_reach: usize,
    /// Model states one UAV can reach.
    pub states: usize,
    /// One UAV's best long-run pops per second in the model.
    pub uav_pops_per_s: f64,
    /// What the laws alone allow: each bubble in reach once per relapse time.
    pub laws_pops_per_s: f64,
    /// The bound on the summed pops per second: the UAVs' model rates
    /// added, or the laws' bound if lower.
    pub pops_per_s: f64,
    /// The most summed pops in any 60 s (for the last-60-s rates).
    pub window_pops: f64,
    /// The most summed pops in one episode of the configured duration,
    /// from the experiment's start sets.
    pub episode_pops: f64,
    /// The most summed cumulative reward (discounted by decision), from
    /// the experiment's start sets.
    pub cumulative_reward_sum: f64,
}

/// Why no bound could be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitError {
    /// The model is too large.
    #[error(
        "the hop model of this world has {states} states per UAV (way-points x (relapse units + 1)^bubbles), \
         more than the {MAX_STATES} it is computed for; fewer bubbles or a shorter relapse time"
    )]
    TooLarge {
        /// The state count.
        states: u128,
    },
    /// More bubbles than the model's bit sets hold.
    #[error("the hop model takes at most 32 bubbles; this world has {0}")]
    TooManyBubbles(usize),
}

/// A directed move of the model: where it goes, the bubbles it can pop
/// and the bubbles it comes at least r from (bit sets).
#[derive(Debug, Clone, Copy)]
struct Hop {
    to: usize,
    /// Bubbles the segment comes closer than r to.
    reach: u32,
    /// Bubbles it is at least r from somewhere (the farthest point of a
    /// segment from a point is an end).
    out: u32,
    /// Bubbles it ends at least r from.
    end_out: u32,
}

/// A move of the model from a state: the next state, the pops it makes
/// and the time it costs, in the model's units ([`UNITS_PER_HOP`] to the
/// shortest move).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Edge {
    to: usize,
    pops: u32,
    cost: u32,
}

/// The deterministic model of one UAV, as a graph over its reachable states.
struct HopModel {
    /// Edges by state.
    edges: Vec<Vec<Edge>>,
    /// The state of each way-point (by grid cell index) with every bubble
    /// available.
    starts: Vec<usize>,
    /// Bubbles some move can pop (a bit set).
    in_reach: u32,
}

fn segment_distance(a: &Point3<f64>, c: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ac = c - a;
    let len2 = ac.norm_squared();
    let s = if len2 == 0.0 { 0.0 } else { ((b - a).dot(&ac) / len2).clamp(0.0, 1.0) };
    (a + ac * s - b).norm()
}

impl HopModel {
    fn build(config: &Config, relapse_units: u32) -> Result<Self, LimitError> {
        let grid = &config.world.grid;
        let r = config.world.acceptance_radius;
        let bubbles: Vec<Point3<f64>> =
            config.world.bubbles.iter().map(|b| Point3::from(b.position)).collect();
        let n = bubbles.len();
        if n > 32 {
            return Err(LimitError::TooManyBubbles(n));
        }
        let cells: Vec<Cell> = grid.cells().collect();
        let base = u128::from(relapse_units) + 1;
        let states = (cells.len() as u128).saturating_mul(base.saturating_pow(n as u32));
        if states > MAX_STATES as u128 {
            return Err(LimitError::TooLarge { states });
        }
        let base = base as usize;
        let index = |c: Cell| grid.cell_index(c) as usize;
        let hops: Vec<Vec<Hop>> = cells
            .iter()
            .map(|&a| {
                let pa = grid.position(a);
                grid.pruned_moves(a)
                    .map(|mv| {
                        let c = a.step(mv);
                        let pc = grid.position(c);
                        let (mut reach, mut out, mut end_out) = (0u32, 0u32, 0u32);
                        for (i, b) in bubbles.iter().enumerate() {
                            reach |= u32::from(segment_distance(&pa, &pc, b) < r) << i;
                            out |= u32::from((pa - b).norm().max((pc - b).norm()) >= r) << i;
                            end_out |= u32::from((pc - b).norm() >= r) << i;
                        }
                        Hop { to: index(c), reach, out, end_out }
                    })
                    .collect()
            })
            .collect();
        // A state: way-point index * base^n + the relapse clocks in base
        // `base` (0: available; j: popped j units ago, capped at the
        // relapse in units).
        let pow: Vec<usize> = (0..n).map(|i| base.pow(i as u32)).collect();
        let clock = |code: usize, i: usize| (code / pow[i]) % base;
        let per_cell = base.pow(n as u32);
        let k = relapse_units as usize;
        let q = UNITS_PER_HOP as usize;
        let mut id = std::collections::HashMap::<usize, usize>::new();
        let mut edges: Vec<Vec<Edge>> = Vec::new();
        let mut queue = std::collections::VecDeque::new();
        // A state's number, given at its first sight (and queued then): the
        // queue hands states out in the order of their numbers.
        let mut intern = |code: usize, queue: &mut std::collections::VecDeque<usize>| {
            let next = id.len();
            *id.entry(code).or_insert_with(|| {
                queue.push_back(code);
                next
            })
        };
        let mut starts = vec![0; cells.len()];
        for &c in &cells {
            starts[index(c)] = intern(index(c) * per_cell, &mut queue);
        }
        while let Some(code) = queue.pop_front() {
            let (cell, clocks) = (code / per_cell, code % per_cell);
            let available: u32 = (0..n).filter(|&i| clock(clocks, i) == 0).map(|i| 1u32 << i).sum();
            // The most pops of each (next state, cost).
            let mut out_edges = std::collections::HashMap::<(usize, u32), u32>::new();
            for hop in &hops[cell] {
                let poppable = hop.reach & available;
                // A move of `units` units of relapse clock (charged `units`
                // at the shortest, else `units - 1`), and every subset of
                // the poppable bubbles (pops are optional).
                for units in q..=k.max(q) {
                    let mut subset = poppable;
                    loop {
                        let mut next = 0;
                        for (i, &place) in pow.iter().enumerate() {
                            let j = clock(clocks, i);
                            let popped_now = subset >> i & 1 == 1;
                            let j = if popped_now {
                                units.min(k)
                            } else if j == 0 {
                                0
                            } else {
                                (j + units).min(k)
                            };
                            let away = if popped_now { hop.end_out } else { hop.out };
                            let relapsed = j >= k && away >> i & 1 == 1;
                            next += if relapsed { 0 } else { j } * place;
                        }
                        let to = intern(hop.to * per_cell + next, &mut queue);
                        let cost = if units == q { units } else { units - 1 } as u32;
                        let e = out_edges.entry((to, cost)).or_insert(0);
                        *e = (*e).max(subset.count_ones());
                        if subset == 0 {
                            break;
                        }
                        subset = (subset - 1) & poppable;
                    }
                }
            }
            let mut list: Vec<Edge> =
                out_edges.into_iter().map(|((to, cost), pops)| Edge { to, pops, cost }).collect();
            list.sort_unstable();
            edges.push(list);
        }
        let in_reach = hops.iter().flatten().fold(0, |bits, h| bits | h.reach);
        Ok(Self { edges, starts, in_reach })
    }

    /// The state of way-point `c` with every bubble available.
    fn start(&self, grid: &perpetua_world::Grid, c: Cell) -> usize {
        self.starts[grid.cell_index(c) as usize]
    }

    /// One row of the dynamic programme: the most pops of the moves that
    /// start within t units, from the rows of t - 1, t - 2, ... (newest
    /// last; a move that runs past the end adds its own pops only).
    fn next_row(&self, rows: &std::collections::VecDeque<Vec<f64>>) -> Vec<f64> {
        self.edges
            .iter()
            .map(|es| {
                es.iter()
                    .map(|e| {
                        let back = e.cost as usize;
                        f64::from(e.pops)
                            + if back < rows.len() { rows[rows.len() - back][e.to] } else { 0.0 }
                    })
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// The most pops of the moves that start within `units` units of time,
    /// from each state (the last may end after them).
    fn most_pops(&self, units: u32) -> Vec<f64> {
        let c = self.max_cost() as usize;
        let mut rows = std::collections::VecDeque::from([vec![0.0; self.edges.len()]]);
        for _ in 0..units {
            let row = self.next_row(&rows);
            rows.push_back(row);
            if rows.len() > c + 1 {
                rows.pop_front();
            }
        }
        rows.pop_back().expect("a row")
    }

    /// The longest time a move costs, in units.
    fn max_cost(&self) -> u32 {
        self.edges.iter().flatten().map(|e| e.cost).max().unwrap_or(1)
    }

    /// An upper bound on the best long-run pops per unit of time from any
    /// state. With V_t the most pops in t units, if V_{tau+m} - V_tau <= D
    /// for every state and the last `max_cost` taus, then so it is for every
    /// later tau: the best rate is at most D / m.
    fn rate_bound(&self) -> f64 {
        let edges: usize = self.edges.iter().map(Vec::len).sum();
        let m = (50_000_000 / edges.max(1)).clamp(200, 2000);
        let c = self.max_cost() as usize;
        let (t, n) = (m.max(c), self.edges.len());
        // Rows 0.. of the programme, the last c + 1 kept, newest last.
        let mut rows = std::collections::VecDeque::from([vec![0.0; n]]);
        let mut saved: Vec<Vec<f64>> = Vec::new();
        let mut gain: f64 = 0.0;
        for tau in 1..=t + m {
            let row = self.next_row(&rows);
            if tau + c >= t && tau <= t {
                saved.push(row.clone());
            } else if tau >= t + m - c {
                let before = &saved[tau - m - (t - c)];
                gain = row.iter().zip(before).map(|(a, b)| a - b).fold(gain, f64::max);
            }
            rows.push_back(row);
            if rows.len() > c + 1 {
                rows.pop_front();
            }
        }
        gain / m as f64
    }

    /// The best discounted pops (one discount per move) from each state,
    /// from above: value iteration plus the most the remaining terms add.
    fn discounted(&self, discount: f64) -> Vec<f64> {
        let most = self.edges.iter().flatten().map(|e| f64::from(e.pops)).fold(0.0, f64::max);
        let mut v = vec![0.0; self.edges.len()];
        let mut tail = most / (1.0 - discount);
        while tail > 1e-9 {
            v = self
                .edges
                .iter()
                .map(|es| es.iter().map(|e| f64::from(e.pops) + discount * v[e.to]).fold(0.0, f64::max))
                .collect();
            tail *= discount;
        }
        v.iter().map(|x| x + tail).collect()
    }
}

/// The bound for `config`'s world, physics and experiment.
pub fn limit(config: &Config) -> Result<Limit, LimitError> {
    let hop_times = measure_hops(config, MEASURED_HOPS);
    let dt = config.physics.dt;
    let hop_s = (hop_times.shortest_s - dt).max(dt);
    let unit_s = hop_s / f64::from(UNITS_PER_HOP);
    let relapse_s = config.world.relapse_time_s;
    let relapse_units = ((relapse_s / unit_s).ceil() as u32).max(1);
    let model = HopModel::build(config, relapse_units)?;
    let uav_pops_per_s = model.rate_bound() / unit_s;
    let grid = &config.world.grid;
    // A move's segment holds its start: a bubble within r of a way-point
    // is in some move's reach (every way-point has a move).
    let bubbles_in_reach = model.in_reach.count_ones() as usize;
    let uavs = config.experiment.uavs as f64;
    let laws_pops_per_s = bubbles_in_reach as f64 / relapse_s;
    let pops_per_s = (uavs * uav_pops_per_s).min(laws_pops_per_s);
    // Each bubble pops in a window of w seconds at most w / relapse + 1 times.
    let window = |w: f64, from_starts: Option<&[Vec<Cell>]>| -> f64 {
        // The moves that start within the window, and the one running when
        // it opens (its pops may fall inside).
        let most = model.most_pops((w / unit_s).floor() as u32 + 1 + model.max_cost());
        let by_model = match from_starts {
            None => uavs * most.iter().copied().fold(0.0, f64::max),
            Some(sets) => sets
                .iter()
                .map(|set| set.iter().map(|&c| most[model.start(grid, c)]).sum::<f64>())
                .fold(0.0, f64::max),
        };
        let by_laws = bubbles_in_reach as f64 * ((w / relapse_s).floor() + 1.0);
        by_model.min(by_laws)
    };
    let sets = config.start_sets();
    let window_pops = window(crate::metrics::FINAL_WINDOW_S, None);
    let episode_pops = window(config.duration_s, Some(&sets));
    let discounted = model.discounted(config.agent.reward_discount);
    let cumulative_reward_sum = sets
        .iter()
        .map(|set| set.iter().map(|&c| discounted[model.start(grid, c)]).sum::<f64>())
        .fold(0.0, f64::max);
    Ok(Limit {
        hop_times,
        hop_s,
        unit_s,
        relapse_units,
        bubbles_in_reach,
        states: model.edges.len(),
        uav_pops_per_s,
        laws_pops_per_s,
        pops_per_s,
        window_pops,
        episode_pops,
        cumulative_reward_sum,
    })
}

#[cfg(test)]
mod tests;
