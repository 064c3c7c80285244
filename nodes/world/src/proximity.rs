//! The proximity index of the thesis's section 3.4: points sorted by x, two
//! binary searches for the window [x - r, x + r], then exact distance checks
//! inside the window. A query costs O(log n + k), k the points in the window.

use nalgebra::Point3;

/// Up to this many points a query reads them all instead of searching.
const LINEAR_SCAN_MAX: usize = 16;

/// A static set of points (the bubbles' registered places) indexed by x.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct ProximityIndex {
    /// (point, id) sorted by x, then id: the window is a contiguous run,
    /// and the exact checks read it in order (no jumps through memory).
    by_x: Vec<(Point3<f64>, u32)>,
    points: Vec<Point3<f64>>,
}

impl ProximityIndex {
    /// Indexes `points`; a point's id is its position in the slice.
    pub fn new(points: &[Point3<f64>]) -> Self {
        let mut by_x: Vec<(Point3<f64>, u32)> =
            points.iter().enumerate().map(|(i, p)| (*p, i as u32)).collect();
        by_x.sort_by(|a, b| a.0.x.total_cmp(&b.0.x).then(a.1.cmp(&b.1)));
        Self { by_x, points: points.to_vec() }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The indexed point with this id.
    pub fn point(&self, id: u32) -> &Point3<f64> {
        &self.points[id as usize]
    }

    /// The points (and ids) whose x lies in [x - r, x + r]: the candidates.
    pub fn x_window(&self, x: f64, r: f64) -> &[(Point3<f64>, u32)] {
        let lo = self.by_x.partition_point(|(p, _)| p.x < x - r);
        let hi = self.by_x.partition_point(|(p, _)| p.x <= x + r);
        &self.by_x[lo..hi.max(lo)]
    }

    /// Calls `found(id, squared distance)` for every point strictly closer
    /// than `r` to `p`, in increasing x; returns the window size k that was
    /// checked. The square root is the caller's: the laws take it only for
    /// a bubble that can pop.
    pub fn for_each_within(&self, p: &Point3<f64>, r: f64, mut found: impl FnMut(u32, f64)) -> usize {
        if self.by_x.len() <= LINEAR_SCAN_MAX {
            // A few points: reading them all costs less than the two binary
            // searches; the window test keeps the answer and the order.
            let (lo, hi, r2) = (p.x - r, p.x + r, r * r);
            let mut k = 0;
            for (q, id) in &self.by_x {
                if q.x >= lo && q.x <= hi {
                    k += 1;
                    let d2 = (q - p).norm_squared();
                    if d2 < r2 {
                        found(*id, d2);
                    }
                }
            }
            return k;
        }
        let window = self.x_window(p.x, r);
        let r2 = r * r;
        for (q, id) in window {
            let d2 = (q - p).norm_squared();
            if d2 < r2 {
                found(*id, d2);
            }
        }
        window.len()
    }

    /// The ids strictly closer than `r` to `p`, sorted by id.
    pub fn within(&self, p: &Point3<f64>, r: f64) -> Vec<u32> {
        let mut ids = Vec::new();
        self.for_each_within(p, r, |id, _| ids.push(id));
        ids.sort_unstable();
        ids
    }

    /// The same answer by checking every point: the O(n) baseline.
    pub fn within_brute_force(&self, p: &Point3<f64>, r: f64) -> Vec<u32> {
        (0..self.points.len() as u32)
            .filter(|&i| (self.points[i as usize] - p).norm_squared() < r * r)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn point() -> impl Strategy<Value = Point3<f64>> {
        (-20.0..20.0f64, -20.0..20.0f64, -5.0..5.0f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
    }

    proptest! {
        #[test]
        fn agrees_with_brute_force(
            points in prop::collection::vec(point(), 0..300),
            queries in prop::collection::vec(point(), 1..20),
            r in 0.01..6.0f64,
        ) {
            let index = ProximityIndex::new(&points);
            for q in &queries {
                prop_assert_eq!(index.within(q, r), index.within_brute_force(q, r));
            }
        }

        #[test]
        fn agrees_on_grids_with_ties_in_x(
            n in 1usize..12, r in 0.1..3.0f64, qx in -1.0..12.0f64, qy in -1.0..12.0f64,
        ) {
            // Many points share each x: the window must keep all of them.
            let points: Vec<_> = (0..n * n)
                .map(|i| Point3::new((i / n) as f64, (i % n) as f64, 2.0))
                .collect();
            let index = ProximityIndex::new(&points);
            let q = Point3::new(qx, qy, 2.0);
            prop_assert_eq!(index.within(&q, r), index.within_brute_force(&q, r));
        }
    }

    #[test]
    fn radius_is_strict() {
        let index = ProximityIndex::new(&[Point3::new(1.0, 0.0, 0.0)]);
        assert!(index.within(&Point3::origin(), 1.0).is_empty());
        assert_eq!(index.within(&Point3::origin(), 1.0 + 1e-9), vec![0]);
    }
}
