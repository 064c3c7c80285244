//! The agent's state as the thesis defines it (chapter 2): the way-point,
//! one time_reward per bubble and the direction of the other UAV, and the
//! dense index that keys the state dictionary.

use serde::{Deserialize, Serialize};

use crate::grid::{Cell, Grid};

/// How long a bubble has been gone (thesis Table 2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TimeReward {
    /// 0: popped less than `recent_pop_s` ago.
    RecentlyPopped,
    /// 2: popped `recent_pop_s` ago or more and not yet back.
    PoppedAWhileAgo,
    /// 3: available for collection.
    Available,
}

impl TimeReward {
    /// The thesis's encoding: 0, 2 or 3.
    pub const fn value(self) -> u8 {
        match self {
            TimeReward::RecentlyPopped => 0,
            TimeReward::PoppedAWhileAgo => 2,
            TimeReward::Available => 3,
        }
    }

    /// From the thesis's encoding.
    pub const fn from_value(v: u8) -> Option<Self> {
        match v {
            0 => Some(TimeReward::RecentlyPopped),
            2 => Some(TimeReward::PoppedAWhileAgo),
            3 => Some(TimeReward::Available),
            _ => None,
        }
    }

    /// The base-3 digit of the dense index: 0, 1, 2 for 0, 2, 3 (also the
    /// Python environment's observation).
    pub const fn code(self) -> u64 {
        match self {
            TimeReward::RecentlyPopped => 0,
            TimeReward::PoppedAWhileAgo => 1,
            TimeReward::Available => 2,
        }
    }

    /// The time reward of a digit, if it is one.
    pub const fn from_code(c: u64) -> Option<Self> {
        match c {
            0 => Some(TimeReward::RecentlyPopped),
            1 => Some(TimeReward::PoppedAWhileAgo),
            2 => Some(TimeReward::Available),
            _ => None,
        }
    }
}

/// Where the other UAV is, when it is at a horizontally adjacent way-point
/// (thesis Table 2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Direction {
    /// 0: no other UAV in proximity (also when it is only above or below).
    None,
    /// 1: negative x.
    NegativeX,
    /// 2: positive x.
    PositiveX,
    /// 3: negative y.
    NegativeY,
    /// 4: positive y.
    PositiveY,
}

impl Direction {
    /// Every direction, by its encoding.
    pub const ALL: [Direction; 5] = [
        Direction::None,
        Direction::NegativeX,
        Direction::PositiveX,
        Direction::NegativeY,
        Direction::PositiveY,
    ];

    /// The thesis's encoding, 0 to 4.
    pub const fn value(self) -> u8 {
        self as u8
    }

    /// From the thesis's encoding.
    pub fn from_value(v: u8) -> Option<Self> {
        Direction::ALL.get(usize::from(v)).copied()
    }

    /// The direction from `me` to `other` if `other` is one horizontal
    /// grid step away at the same height.
    pub fn between(me: Cell, other: Cell) -> Direction {
        if me.iz != other.iz {
            return Direction::None;
        }
        match (other.ix - me.ix, other.iy - me.iy) {
            (-1, 0) => Direction::NegativeX,
            (1, 0) => Direction::PositiveX,
            (0, -1) => Direction::NegativeY,
            (0, 1) => Direction::PositiveY,
            _ => Direction::None,
        }
    }
}

/// S = (x, y, z, time_reward_1..M, direction).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct UavState {
    /// The way-point the UAV is at (nearest its measured position).
    pub waypoint: Cell,
    /// One per bubble, in registry order.
    pub time_rewards: Vec<TimeReward>,
    /// The direction of the nearest horizontally adjacent other UAV.
    pub direction: Direction,
}

/// The dense numbering of states for a grid and a bubble count:
/// index = (pos * 3^M + tcode) * 5 + direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateSpace {
    grid: Grid,
    bubbles: u32,
    pow3: u64,
}

impl StateSpace {
    /// The numbering, or `None` when the state count overflows a u64.
    pub fn new(grid: &Grid, bubbles: usize) -> Option<Self> {
        let bubbles = u32::try_from(bubbles).ok()?;
        let pow3 = 3u64.checked_pow(bubbles)?;
        grid.cell_count().checked_mul(pow3)?.checked_mul(5)?;
        Some(Self { grid: grid.clone(), bubbles, pow3 })
    }

    /// The grid of the way-points.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Number of states: 1080 for the thesis's world.
    pub fn size(&self) -> u64 {
        self.grid.cell_count() * self.pow3 * 5
    }

    /// The dense index of a state of this space.
    pub fn index(&self, s: &UavState) -> u64 {
        debug_assert_eq!(s.time_rewards.len(), self.bubbles as usize);
        self.index_of(s.waypoint, s.time_rewards.iter().copied(), s.direction)
    }

    /// The dense index of the state made of these fields (one time_reward
    /// per bubble, in registry order).
    pub fn index_of(
        &self,
        waypoint: Cell,
        time_rewards: impl Iterator<Item = TimeReward>,
        direction: Direction,
    ) -> u64 {
        self.index_of_code(waypoint, Self::time_code(time_rewards), direction)
    }

    /// The time_rewards' part of the dense index (shared by every UAV at one time).
    pub fn time_code(time_rewards: impl Iterator<Item = TimeReward>) -> u64 {
        time_rewards.fold(0u64, |acc, t| acc * 3 + t.code())
    }

    /// The dense index from the way-point, [`StateSpace::time_code`] and the direction.
    pub fn index_of_code(&self, waypoint: Cell, time_code: u64, direction: Direction) -> u64 {
        (self.grid.cell_index(waypoint) * self.pow3 + time_code) * 5 + u64::from(direction.value())
    }

    /// The way-point of a dense index.
    pub fn waypoint(&self, index: u64) -> Cell {
        self.grid.cell_of_index(index / 5 / self.pow3)
    }

    /// The state of a dense index (inverse of [`StateSpace::index`]).
    pub fn state(&self, index: u64) -> UavState {
        let direction = Direction::ALL[(index % 5) as usize];
        let rest = index / 5;
        let mut tcode = rest % self.pow3;
        let waypoint = self.grid.cell_of_index(rest / self.pow3);
        let mut time_rewards = vec![TimeReward::Available; self.bubbles as usize];
        for t in time_rewards.iter_mut().rev() {
            *t = TimeReward::from_code(tcode % 3).expect("a base-3 digit");
            tcode /= 3;
        }
        UavState { waypoint, time_rewards, direction }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn thesis_grid() -> Grid {
        Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 }
    }

    #[test]
    fn all_1080_thesis_states_have_distinct_indices_and_decode_back() {
        let grid = thesis_grid();
        let space = StateSpace::new(&grid, 3).unwrap();
        assert_eq!(space.size(), 1080);
        let codes = [TimeReward::RecentlyPopped, TimeReward::PoppedAWhileAgo, TimeReward::Available];
        let mut seen = HashSet::new();
        for waypoint in grid.cells() {
            for a in codes {
                for b in codes {
                    for c in codes {
                        for direction in Direction::ALL {
                            let s = UavState { waypoint, time_rewards: vec![a, b, c], direction };
                            let i = space.index(&s);
                            assert!(i < 1080);
                            assert!(seen.insert(i), "duplicate index {i}");
                            assert_eq!(space.state(i), s);
                        }
                    }
                }
            }
        }
        assert_eq!(seen.len(), 1080);
    }

    #[test]
    fn index_follows_the_documented_formula() {
        let grid = thesis_grid();
        let space = StateSpace::new(&grid, 3).unwrap();
        // cell (1,0,1): pos = (1*2+0)*2+1 = 5; time rewards (3,0,2): codes
        // (2,0,1): tcode = 2*9+0*3+1 = 19; direction 4.
        let s = UavState {
            waypoint: Cell::new(1, 0, 1),
            time_rewards: vec![
                TimeReward::Available,
                TimeReward::RecentlyPopped,
                TimeReward::PoppedAWhileAgo,
            ],
            direction: Direction::PositiveY,
        };
        assert_eq!(space.index(&s), (5 * 27 + 19) * 5 + 4);
    }

    #[test]
    fn overflowing_state_space_is_refused() {
        let grid = Grid { origin: [0.0; 3], size: [100, 100, 100], spacing: 1.0 };
        assert!(StateSpace::new(&grid, 20).is_some());
        assert!(StateSpace::new(&grid, 40).is_none());
    }

    #[test]
    fn direction_only_for_horizontal_neighbours() {
        let me = Cell::new(1, 1, 1);
        assert_eq!(Direction::between(me, Cell::new(0, 1, 1)), Direction::NegativeX);
        assert_eq!(Direction::between(me, Cell::new(2, 1, 1)), Direction::PositiveX);
        assert_eq!(Direction::between(me, Cell::new(1, 0, 1)), Direction::NegativeY);
        assert_eq!(Direction::between(me, Cell::new(1, 2, 1)), Direction::PositiveY);
        assert_eq!(Direction::between(me, Cell::new(1, 1, 0)), Direction::None);
        assert_eq!(Direction::between(me, Cell::new(0, 0, 1)), Direction::None);
        assert_eq!(Direction::between(me, me), Direction::None);
    }
}
