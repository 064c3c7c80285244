//! The way-point grid and the six moves between its points.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// A way-point of the grid, as indices counted from the grid's low corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Index along x.
    pub ix: i32,
    /// Index along y.
    pub iy: i32,
    /// Index along z.
    pub iz: i32,
}

impl Cell {
    /// The cell at indices (ix, iy, iz).
    pub const fn new(ix: i32, iy: i32, iz: i32) -> Self {
        Self { ix, iy, iz }
    }

    /// The cell one grid step away in the direction of `mv` (maybe off the grid).
    pub fn step(self, mv: Move) -> Self {
        let [dx, dy, dz] = mv.delta();
        Self::new(self.ix + dx, self.iy + dy, self.iz + dz)
    }

    /// Grid Manhattan distance, in grid steps.
    pub fn manhattan(self, other: Cell) -> u32 {
        self.ix.abs_diff(other.ix) + self.iy.abs_diff(other.iy) + self.iz.abs_diff(other.iz)
    }
}

/// One grid step along an axis: the thesis's six actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Move {
    /// -x
    MoveLeft,
    /// +x
    MoveRight,
    /// -y
    MoveBackward,
    /// +y
    MoveForward,
    /// -z
    MoveDown,
    /// +z
    MoveUp,
}

impl Move {
    /// Every move, in the order the planner tries them (left, right,
    /// backward, forward, down, up); also the order of a Q row.
    pub const ALL: [Move; 6] = [
        Move::MoveLeft,
        Move::MoveRight,
        Move::MoveBackward,
        Move::MoveForward,
        Move::MoveDown,
        Move::MoveUp,
    ];

    /// The change of cell indices.
    pub const fn delta(self) -> [i32; 3] {
        match self {
            Move::MoveLeft => [-1, 0, 0],
            Move::MoveRight => [1, 0, 0],
            Move::MoveBackward => [0, -1, 0],
            Move::MoveForward => [0, 1, 0],
            Move::MoveDown => [0, 0, -1],
            Move::MoveUp => [0, 0, 1],
        }
    }

    /// The thesis's (and the ROS messages') name: `move_left`, ...
    pub const fn name(self) -> &'static str {
        match self {
            Move::MoveLeft => "move_left",
            Move::MoveRight => "move_right",
            Move::MoveBackward => "move_backward",
            Move::MoveForward => "move_forward",
            Move::MoveDown => "move_down",
            Move::MoveUp => "move_up",
        }
    }

    /// The move with the thesis's name, if any.
    pub fn from_name(name: &str) -> Option<Move> {
        Move::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Position of this move in [`Move::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Moves as messages list them: `1 (move_right), 3 (move_forward)`, each
/// with its action index.
pub fn moves_text(moves: impl Iterator<Item = Move>) -> String {
    moves.map(|m| format!("{} ({})", m.index(), m.name())).collect::<Vec<_>>().join(", ")
}

impl std::fmt::Display for Move {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A regular grid of way-points: `size` points per axis from `origin`,
/// `spacing` metres apart (ENU).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Position of the low corner (index 0, 0, 0), metres.
    pub origin: [f64; 3],
    /// Way-points per axis.
    pub size: [u32; 3],
    /// Distance between neighbouring way-points, metres.
    pub spacing: f64,
}

impl Grid {
    /// Number of way-points.
    pub fn cell_count(&self) -> u64 {
        self.size.iter().map(|&n| u64::from(n)).product()
    }

    /// Whether the cell lies on the grid.
    #[inline]
    pub fn contains(&self, c: Cell) -> bool {
        let inside = |i: i32, n: u32| i >= 0 && (i as i64) < n as i64;
        inside(c.ix, self.size[0]) && inside(c.iy, self.size[1]) && inside(c.iz, self.size[2])
    }

    /// The way-point's position, metres.
    #[inline]
    pub fn position(&self, c: Cell) -> Point3<f64> {
        let s = self.spacing;
        Point3::new(
            self.origin[0] + s * f64::from(c.ix),
            self.origin[1] + s * f64::from(c.iy),
            self.origin[2] + s * f64::from(c.iz),
        )
    }

    /// The way-point nearest a measured position (clamped onto the grid).
    pub fn nearest_cell(&self, p: &Point3<f64>) -> Cell {
        let axis = |v: f64, o: f64, n: u32| -> i32 {
            let i = ((v - o) / self.spacing).round();
            i.clamp(0.0, f64::from(n.max(1) - 1)) as i32
        };
        Cell::new(
            axis(p.x, self.origin[0], self.size[0]),
            axis(p.y, self.origin[1], self.size[1]),
            axis(p.z, self.origin[2], self.size[2]),
        )
    }

    /// [`Grid::nearest_cell`], checked first against the cell of the last
    /// position (`previous`, at `centre` as [`Grid::cell_centre`] gives
    /// it): a UAV stays in its cell for many ticks, and its tracker keeps
    /// the centre, so the check needs no rounding and no index arithmetic.
    #[inline]
    pub fn nearest_cell_near(&self, p: &Point3<f64>, previous: Cell, centre: &Point3<f64>) -> Cell {
        // Inside the previous cell's box shrunk by a margin far above the
        // rounding error of nearest_cell's arithmetic: the same cell. A NaN
        // centre (off the grid) fails the test.
        let half = self.spacing * (0.5 - 1e-9);
        if (p.x - centre.x).abs() < half && (p.y - centre.y).abs() < half && (p.z - centre.z).abs() < half {
            previous
        } else {
            self.nearest_cell(p)
        }
    }

    /// The position of `c` for [`Grid::nearest_cell_near`]: NaN when `c` is
    /// off the grid.
    pub fn cell_centre(&self, c: Cell) -> Point3<f64> {
        if self.contains(c) {
            self.position(c)
        } else {
            Point3::new(f64::NAN, f64::NAN, f64::NAN)
        }
    }

    /// The way-point exactly at `p` (within 1e-6 of a grid spacing), if any.
    pub fn cell_at(&self, p: &Point3<f64>) -> Option<Cell> {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return None;
        }
        let c = self.nearest_cell(p);
        ((self.position(c) - p).norm() <= 1e-6 * self.spacing).then_some(c)
    }

    /// The thesis's pruned action list: the moves that stay on the grid.
    pub fn pruned_moves(&self, c: Cell) -> impl Iterator<Item = Move> + '_ {
        Move::ALL.into_iter().filter(move |m| self.contains(c.step(*m)))
    }

    /// The dense index of a cell: (ix * ny + iy) * nz + iz.
    #[inline]
    pub fn cell_index(&self, c: Cell) -> u64 {
        let [_, ny, nz] = self.size.map(u64::from);
        (c.ix as u64 * ny + c.iy as u64) * nz + c.iz as u64
    }

    /// The cell of a dense index (inverse of [`Grid::cell_index`]).
    pub fn cell_of_index(&self, index: u64) -> Cell {
        let [_, ny, nz] = self.size.map(u64::from);
        Cell::new((index / (ny * nz)) as i32, ((index / nz) % ny) as i32, (index % nz) as i32)
    }

    /// Every cell, in dense-index order.
    pub fn cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.cell_count()).map(|i| self.cell_of_index(i))
    }

    /// The way-points' coordinates, for messages that say what is allowed:
    /// `x must be one of {-2, -1}, y of {0, 1}, z of {2, 3}`.
    pub fn coordinates_text(&self) -> String {
        let axis = |a: usize| {
            let vals: Vec<String> = (0..self.size[a])
                .map(|i| format!("{}", self.origin[a] + self.spacing * f64::from(i)))
                .collect();
            vals.join(", ")
        };
        format!("x must be one of {{{}}}, y of {{{}}}, z of {{{}}}", axis(0), axis(1), axis(2))
    }

    /// Unit vector of a grid step, for offsets in metres.
    pub fn step_vector(&self, mv: Move) -> Vector3<f64> {
        let [dx, dy, dz] = mv.delta();
        Vector3::new(f64::from(dx), f64::from(dy), f64::from(dz)) * self.spacing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thesis_grid() -> Grid {
        Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 }
    }

    #[test]
    fn thesis_grid_has_eight_waypoints_and_three_moves_each() {
        let g = thesis_grid();
        assert_eq!(g.cells().count(), 8);
        for c in g.cells() {
            assert_eq!(g.pruned_moves(c).count(), 3, "{c:?}");
            assert_eq!(g.cell_of_index(g.cell_index(c)), c);
        }
        assert_eq!(g.position(Cell::new(1, 1, 1)), Point3::new(-1.0, 1.0, 3.0));
    }

    #[test]
    fn nearest_and_exact_cells() {
        let g = thesis_grid();
        assert_eq!(g.nearest_cell(&Point3::new(-1.4, 0.6, 9.0)), Cell::new(1, 1, 1));
        assert_eq!(g.cell_at(&Point3::new(-2.0, 1.0, 2.0)), Some(Cell::new(0, 1, 0)));
        assert_eq!(g.cell_at(&Point3::new(-1.5, 1.0, 2.0)), None);
        assert_eq!(g.cell_at(&Point3::new(-3.0, 1.0, 2.0)), None);
        assert_eq!(g.cell_at(&Point3::new(f64::NAN, 1.0, 2.0)), None);
    }

    #[test]
    fn move_names_round_trip() {
        for m in Move::ALL {
            assert_eq!(Move::from_name(m.name()), Some(m));
            assert_eq!(Move::ALL[m.index()], m);
        }
        assert_eq!(Move::from_name("move_sideways"), None);
    }

    proptest::proptest! {
        #[test]
        fn the_cell_checked_against_the_last_one_is_the_nearest_cell(
            x in -4.0f64..2.0, y in -2.0f64..4.0, z in 0.0f64..6.0, ix in -1i32..3, iy in -1i32..3, iz in -1i32..3,
        ) {
            let g = Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 };
            let p = Point3::new(x, y, z);
            let previous = Cell::new(ix, iy, iz);
            proptest::prop_assert_eq!(g.nearest_cell_near(&p, previous, &g.cell_centre(previous)), g.nearest_cell(&p));
        }
    }
}
