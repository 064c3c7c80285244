//! The laws of the environment (docs/world.md): pops, relapses and
//! collisions, and the two services that change the bubble registry.
//! Time comes in as an argument; nothing here reads a clock.

use nalgebra::Point3;
use serde::Serialize;

use crate::config::{WorldConfig, TIME_EPSILON};
use crate::grid::Cell;
use crate::proximity::ProximityIndex;
use crate::state::TimeReward;

/// A bubble of the registry and whether it is in the world now.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Bubble {
    /// Model name.
    pub name: String,
    /// Registered place.
    pub position: Point3<f64>,
    /// Its way-point.
    pub cell: Cell,
    /// In the world (not popped).
    pub available: bool,
    /// Simulated time of the last pop (or delete), if any.
    pub popped_at: Option<f64>,
}

/// A bubble popped by a UAV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Pop {
    /// Index of the bubble in the registry.
    pub bubble: usize,
    /// The UAV credited with it (the nearer one on a tie of two).
    pub uav: usize,
    /// Distance from the UAV to the bubble's centre at the pop, metres.
    pub distance: f64,
}

/// What one application of the laws changed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LawsOutcome {
    /// Bubbles popped this tick, by bubble index.
    pub pops: Vec<Pop>,
    /// Bubbles that relapsed (were added back) this tick.
    pub relapses: Vec<usize>,
    /// New collision events this tick.
    pub collisions: u32,
    /// Whether a pair of UAVs came into or out of contact this tick.
    pub contacts_changed: bool,
}

/// The bubbles, their proximity index and the collision bookkeeping.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct World {
    config: WorldConfig,
    bubbles: Vec<Bubble>,
    index: ProximityIndex,
    /// Popped bubbles, so relapse checks do not scan the whole registry.
    popped: Vec<usize>,
    /// For each UAV pair (i < j), whether they are closer than the
    /// collision distance: an approach counts once.
    in_contact: Vec<bool>,
    collisions: u64,
    /// Collision events each UAV took part in.
    uav_collisions: Vec<u32>,
    /// Scratch for the pops of one tick: (bubble, uav, distance).
    candidates: Vec<(usize, usize, f64)>,
}

impl World {
    /// All bubbles available, no collisions yet. The config must be valid
    /// (bubbles on way-points), as the engine's loader ensures.
    pub fn new(config: &WorldConfig, uavs: usize) -> Self {
        let bubbles: Vec<Bubble> = config
            .bubbles
            .iter()
            .map(|b| {
                let position = Point3::from(b.position);
                Bubble {
                    name: b.name.clone(),
                    position,
                    cell: config.grid.nearest_cell(&position),
                    available: true,
                    popped_at: None,
                }
            })
            .collect();
        let positions: Vec<_> = bubbles.iter().map(|b| b.position).collect();
        Self {
            config: config.clone(),
            index: ProximityIndex::new(&positions),
            bubbles,
            popped: Vec::new(),
            in_contact: vec![false; uavs * uavs.saturating_sub(1) / 2],
            collisions: 0,
            uav_collisions: vec![0; uavs],
            candidates: Vec::new(),
        }
    }

    /// The configuration the world was made from.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The registry.
    pub fn bubbles(&self) -> &[Bubble] {
        &self.bubbles
    }

    /// Collision events so far.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// Collision events each UAV took part in (each event counts for both).
    #[inline]
    pub fn uav_collisions(&self) -> &[u32] {
        &self.uav_collisions
    }

    /// The index of the bubble named `name`.
    pub fn bubble_named(&self, name: &str) -> Option<usize> {
        self.bubbles.iter().position(|b| b.name == name)
    }

    /// The thesis's time_reward of bubble `i` at time `t`.
    #[inline]
    pub fn time_reward(&self, i: usize, t: f64) -> TimeReward {
        let b = &self.bubbles[i];
        match b.popped_at {
            _ if b.available => TimeReward::Available,
            Some(at) if t - at + TIME_EPSILON < self.config.recent_pop_s => TimeReward::RecentlyPopped,
            _ => TimeReward::PoppedAWhileAgo,
        }
    }

    /// A simulated time before which no bubble's [`World::time_reward`] can
    /// change from what it is at `t`, unless the world changes (a pop, a
    /// relapse, a model added or deleted): the earliest end of a recent
    /// pop, a little early; infinity when no pop is recent.
    pub fn time_rewards_hold_until(&self, t: f64) -> f64 {
        // 1e-6 s early: far above the rounding of `time_reward`'s test,
        // far below a tick.
        let recent = self.config.recent_pop_s;
        (0..self.bubbles.len())
            .filter(|&i| self.time_reward(i, t) == TimeReward::RecentlyPopped)
            .filter_map(|i| self.bubbles[i].popped_at)
            .map(|at| at + recent - TIME_EPSILON - 1e-6)
            .fold(f64::INFINITY, f64::min)
    }

    /// Applies the laws at time `t` to the UAVs' measured positions, in the
    /// order of docs/world.md: collisions, pops, relapses.
    #[inline]
    pub fn apply_laws(&mut self, t: f64, positions: &[Point3<f64>]) -> LawsOutcome {
        let (collisions, contacts_changed) = self.count_collisions(positions);
        let mut outcome = LawsOutcome { collisions, contacts_changed, ..Default::default() };
        self.apply_pops(t, positions, &mut outcome.pops);
        self.apply_relapses(t, positions, &mut outcome.relapses);
        outcome
    }

    // The three laws run every tick, each from one place: inlined there
    // (-4 M instructions in 8 episodes with the proximity index's
    // squared distances, BENCHMARKS.md).
    #[inline]
    fn count_collisions(&mut self, positions: &[Point3<f64>]) -> (u32, bool) {
        let limit2 = self.config.collision_distance.powi(2);
        let mut new = 0;
        let mut changed = false;
        // Pairs in the order (0, 1), (0, 2) ... (1, 2) ..., as `in_contact`
        // holds them; slices rather than indices, as this runs every tick.
        let mut contacts = self.in_contact.iter_mut();
        for (i, a) in positions.iter().enumerate() {
            for (j, b) in positions.iter().enumerate().skip(i + 1) {
                let close = (a - b).norm_squared() < limit2;
                let contact = contacts.next().expect("one contact flag per pair");
                if close && !*contact {
                    new += 1;
                    self.uav_collisions[i] += 1;
                    self.uav_collisions[j] += 1;
                }
                changed |= close != *contact;
                *contact = close;
            }
        }
        self.collisions += u64::from(new);
        (new, changed)
    }

    #[inline]
    fn apply_pops(&mut self, t: f64, positions: &[Point3<f64>], pops: &mut Vec<Pop>) {
        let r = self.config.acceptance_radius;
        self.candidates.clear();
        for (uav, p) in positions.iter().enumerate() {
            let (bubbles, candidates) = (&self.bubbles, &mut self.candidates);
            self.index.for_each_within(p, r, |id, distance2| {
                if bubbles[id as usize].available {
                    candidates.push((id as usize, uav, distance2.sqrt()));
                }
            });
        }
        if self.candidates.is_empty() {
            return;
        }
        // Per bubble the nearer UAV wins, the lower id on a tie; the sort
        // puts that UAV first and makes the order of pops deterministic.
        self.candidates.sort_by(|a, b| a.0.cmp(&b.0).then(a.2.total_cmp(&b.2)).then(a.1.cmp(&b.1)));
        self.candidates.dedup_by_key(|c| c.0);
        for &(bubble, uav, distance) in &self.candidates {
            let b = &mut self.bubbles[bubble];
            b.available = false;
            b.popped_at = Some(t);
            self.popped.push(bubble);
            pops.push(Pop { bubble, uav, distance });
        }
    }

    #[inline]
    fn apply_relapses(&mut self, t: f64, positions: &[Point3<f64>], relapses: &mut Vec<usize>) {
        let (r, relapse_time) = (self.config.acceptance_radius, self.config.relapse_time_s);
        let bubbles = &mut self.bubbles;
        self.popped.retain(|&i| {
            let b = &mut bubbles[i];
            let due = b.popped_at.is_some_and(|at| t - at + TIME_EPSILON >= relapse_time);
            // The distances only once the relapse time has passed.
            let relapse = due && positions.iter().all(|p| (p - b.position).norm() >= r);
            if relapse {
                b.available = true;
                relapses.push(i);
            }
            !relapse
        });
        relapses.sort_unstable();
    }

    /// The `/delete_model` service: pops a bubble without reward at `t`;
    /// the relapse law then applies as after any pop.
    pub fn delete_model(&mut self, name: &str, t: f64) -> Result<usize, String> {
        let i = self.bubble_named(name).ok_or_else(|| self.unknown(name))?;
        let b = &mut self.bubbles[i];
        if !b.available {
            return Err(format!("bubble '{name}' is already popped (deleted); nothing to delete"));
        }
        b.available = false;
        b.popped_at = Some(t);
        self.popped.push(i);
        Ok(i)
    }

    /// The `/add_model` service: restores a popped bubble now, at its
    /// registered place; a given position must be that place.
    pub fn add_model(&mut self, name: &str, position: Option<[f64; 3]>) -> Result<usize, String> {
        let i = self.bubble_named(name).ok_or_else(|| self.unknown(name))?;
        let b = &self.bubbles[i];
        if let Some(p) = position {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(format!("position {p:?} for '{name}' is not finite"));
            }
            if (Point3::from(p) - b.position).norm() > 1e-6 {
                let at = b.position;
                return Err(format!(
                    "position {p:?} is not the registered place of '{name}', which is [{}, {}, {}]; \
                     give that position or none",
                    at.x, at.y, at.z
                ));
            }
        }
        if b.available {
            return Err(format!("bubble '{name}' is already in the world; nothing to add"));
        }
        self.bubbles[i].available = true;
        self.popped.retain(|&j| j != i);
        Ok(i)
    }

    fn unknown(&self, name: &str) -> String {
        let names: Vec<&str> = self.bubbles.iter().map(|b| b.name.as_str()).collect();
        format!("no bubble named '{name}' in the registry; known: {}", names.join(", "))
    }
}

#[cfg(test)]
mod tests;
