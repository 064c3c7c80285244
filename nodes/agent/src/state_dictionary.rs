//! The thesis's state dictionary: each visited state's action q-value
//! pairs over its pruned action list, q = 0 when the state is first seen.

use perpetua_world::{Grid, Move, StateSpace, UavState};
use rand::Rng;
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

/// One state's action q-value pairs, indexed as [`Move::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActionValues {
    q: [f64; 6],
    /// Bit i set when `Move::ALL[i]` is in the pruned action list.
    pruned: u8,
}

impl ActionValues {
    fn new(grid: &Grid, s: &UavState) -> Self {
        let pruned = grid.pruned_moves(s.waypoint).fold(0u8, |m, mv| m | 1 << mv.index());
        Self { q: [0.0; 6], pruned }
    }

    /// The pruned action list, in [`Move::ALL`] order.
    pub fn actions(&self) -> impl Iterator<Item = Move> + '_ {
        Move::ALL.into_iter().filter(|m| self.pruned & (1 << m.index()) != 0)
    }

    /// Q(s, a), for a move of the pruned list.
    pub fn q(&self, mv: Move) -> Option<f64> {
        (self.pruned & (1 << mv.index()) != 0).then(|| self.q[mv.index()])
    }

    /// max_a Q(s, a) over the pruned list (0 if it is empty).
    pub fn max_q(&self) -> f64 {
        self.actions().map(|m| self.q[m.index()]).reduce(f64::max).unwrap_or(0.0)
    }

    /// The optimal action: argmax q, ties broken uniformly by `rng`.
    pub fn optimal(&self, rng: &mut impl Rng) -> Option<Move> {
        let best = self.max_q();
        let ties: MoveSet = self.actions().filter(|m| self.q[m.index()] == best).collect();
        ties.pick(rng)
    }

    /// A uniformly random action of the pruned list.
    pub fn random(&self, rng: &mut impl Rng) -> Option<Move> {
        let all: MoveSet = self.actions().collect();
        all.pick(rng)
    }
}

use move_set::MoveSet;

/// At most six moves, without allocating: a decision must not allocate.
mod move_set {
    use perpetua_world::Move;
    use rand::Rng;

    pub(super) struct MoveSet {
        moves: [Move; 6],
        len: usize,
    }

    impl FromIterator<Move> for MoveSet {
        fn from_iter<I: IntoIterator<Item = Move>>(iter: I) -> Self {
            let mut t = MoveSet { moves: [Move::MoveLeft; 6], len: 0 };
            for m in iter {
                t.moves[t.len] = m;
                t.len += 1;
            }
            t
        }
    }

    impl MoveSet {
        pub(super) fn pick(&self, rng: &mut impl Rng) -> Option<Move> {
            match self.len {
                0 => None,
                1 => Some(self.moves[0]),
                n => Some(self.moves[rng.random_range(0..n)]),
            }
        }
    }
}

/// The state dictionary, keyed by the dense state index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateDictionary {
    grid: Grid,
    space: StateSpace,
    entries: FxHashMap<u64, ActionValues>,
}

impl StateDictionary {
    /// An empty dictionary for states of `space` on `grid`.
    pub fn new(grid: Grid, space: StateSpace) -> Self {
        Self { grid, space, entries: FxHashMap::default() }
    }

    /// States visited: entries in the dictionary.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no state has been visited.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The dense index of a state.
    pub fn index(&self, s: &UavState) -> u64 {
        self.space.index(s)
    }

    /// Each visited state's dense index and action q-values, in no order.
    pub fn entries(&self) -> impl Iterator<Item = (u64, &ActionValues)> {
        self.entries.iter().map(|(&i, v)| (i, v))
    }

    /// Whether the state of dense index `index` has been visited.
    pub fn contains(&self, index: u64) -> bool {
        self.entries.contains_key(&index)
    }

    /// Removes a state's entry: the undo of the visit that made it.
    pub fn forget(&mut self, index: u64) {
        self.entries.remove(&index);
    }

    /// The entry of `s`, made with q = 0 for its pruned actions if new.
    pub fn visit(&mut self, s: &UavState) -> (u64, &mut ActionValues) {
        let index = self.space.index(s);
        let grid = &self.grid;
        (index, self.entries.entry(index).or_insert_with(|| ActionValues::new(grid, s)))
    }

    /// The entry of an already visited state.
    pub fn get(&self, index: u64) -> Option<&ActionValues> {
        self.entries.get(&index)
    }

    /// The visited states' indices, sorted (for snapshots and tests).
    pub fn visited(&self) -> Vec<u64> {
        let mut v: Vec<u64> = self.entries.keys().copied().collect();
        v.sort_unstable();
        v
    }

    /// Q(s,a) = (1 - alpha) Q(s,a) + alpha (r + gamma max_a' Q(s',a')),
    /// adding s' to the dictionary if it is new. Returns the new Q(s,a).
    pub fn update(&mut self, s: u64, a: Move, reward: f64, next: &UavState, alpha: f64, gamma: f64) -> f64 {
        let max_next = self.visit(next).1.max_q();
        let entry = self.entries.get_mut(&s).expect("the decision's state was visited");
        let q = &mut entry.q[a.index()];
        *q = (1.0 - alpha) * *q + alpha * (reward + gamma * max_next);
        *q
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use perpetua_world::{Cell, Direction, TimeReward};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn dictionary() -> StateDictionary {
        let grid = Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 };
        let space = StateSpace::new(&grid, 3).unwrap();
        StateDictionary::new(grid, space)
    }

    fn state(ix: i32, iy: i32, iz: i32) -> UavState {
        UavState {
            waypoint: Cell::new(ix, iy, iz),
            time_rewards: vec![TimeReward::Available; 3],
            direction: Direction::None,
        }
    }

    #[test]
    fn new_states_start_at_zero_over_the_pruned_list() {
        let mut d = dictionary();
        let (_, values) = d.visit(&state(0, 0, 0));
        let actions: Vec<Move> = values.actions().collect();
        assert_eq!(actions, vec![Move::MoveRight, Move::MoveForward, Move::MoveUp]);
        assert_eq!(values.q(Move::MoveLeft), None);
        assert_eq!(values.q(Move::MoveUp), Some(0.0));
        assert_eq!(d.len(), 1);
    }

    #[test]
    fn the_q_update_is_as_written() {
        let mut d = dictionary();
        let (s, _) = d.visit(&state(0, 0, 0));
        let next = state(1, 0, 0);
        // max over s' is 0 at first: q = 0.9 * 0 + 0.1 * (1 + 0.95 * 0).
        assert!((d.update(s, Move::MoveRight, 1.0, &next, 0.1, 0.95) - 0.1).abs() < 1e-15);
        assert_eq!(d.len(), 2, "s' entered the dictionary");
        // Give s' a value, then update again: 0.9 * 0.1 + 0.1 * (0 + 0.95 * 0.5).
        let (s2, _) = d.visit(&next);
        d.entries.get_mut(&s2).unwrap().q[Move::MoveLeft.index()] = 0.5;
        let q = d.update(s, Move::MoveRight, 0.0, &next, 0.1, 0.95);
        assert!((q - (0.9 * 0.1 + 0.1 * 0.95 * 0.5)).abs() < 1e-15, "{q}");
    }

    #[test]
    fn ties_are_broken_at_random_by_the_seeded_generator() {
        let mut d = dictionary();
        let (_, values) = d.visit(&state(0, 0, 0));
        let values = *values;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let picks: Vec<Move> = (0..300).map(|_| values.optimal(&mut rng).unwrap()).collect();
        for m in [Move::MoveRight, Move::MoveForward, Move::MoveUp] {
            let n = picks.iter().filter(|&&p| p == m).count();
            assert!((60..140).contains(&n), "{m}: {n}");
        }
        let mut rng2 = ChaCha8Rng::seed_from_u64(9);
        let again: Vec<Move> = (0..300).map(|_| values.optimal(&mut rng2).unwrap()).collect();
        assert_eq!(picks, again);
    }

    #[test]
    fn a_unique_maximum_is_always_chosen() {
        let mut d = dictionary();
        let (s, _) = d.visit(&state(0, 0, 0));
        d.update(s, Move::MoveUp, 1.0, &state(0, 0, 1), 0.1, 0.95);
        let values = *d.get(s).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!((0..50).all(|_| values.optimal(&mut rng) == Some(Move::MoveUp)));
    }
}
