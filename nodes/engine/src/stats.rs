//! The statistics of the thesis comparison: descriptive summaries and the
//! two-sided tests of docs/experiment.md (Welch's t, Mann-Whitney U with the
//! normal approximation, tie and continuity corrections, as scipy's
//! `mannwhitneyu(method="asymptotic")`; Brown-Forsythe, i.e. Levene's test
//! centred on the median).

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, Normal, StudentsT};

/// Mean, sample standard deviation, min and max.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1).
    pub sd: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Summary {
    /// The summary of `xs` (all NaN when empty).
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        Self {
            n,
            mean,
            sd: variance(xs).sqrt(),
            min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// Two samples of a metric as the experiment compares two algorithms:
/// means, sample standard deviations and the two-sided p-values of
/// Welch's t, Mann-Whitney U and Brown-Forsythe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoSamples {
    /// Summary of the first.
    pub a: Summary,
    /// Summary of the second.
    pub b: Summary,
    /// Welch's t, two-sided.
    pub welch_p: f64,
    /// Mann-Whitney U, two-sided.
    pub mann_whitney_p: f64,
    /// Brown-Forsythe, equal variances.
    pub brown_forsythe_p: f64,
}

impl TwoSamples {
    /// The comparison of `xs` with `ys`.
    pub fn of(xs: &[f64], ys: &[f64]) -> Self {
        Self {
            a: Summary::of(xs),
            b: Summary::of(ys),
            welch_p: welch_t_test(xs, ys),
            mann_whitney_p: mann_whitney_u_test(xs, ys),
            brown_forsythe_p: brown_forsythe_test(&[xs, ys]),
        }
    }
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

fn variance(xs: &[f64]) -> f64 {
    let m = mean(xs);
    xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() as f64 - 1.0)
}

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// p when a statistic is degenerate: equal samples differ by nothing.
fn degenerate(no_difference: bool) -> f64 {
    if no_difference {
        1.0
    } else {
        0.0
    }
}

/// Welch's two-sided t-test of equal means; NaN with fewer than 2 values a side.
pub fn welch_t_test(a: &[f64], b: &[f64]) -> f64 {
    if a.len() < 2 || b.len() < 2 {
        return f64::NAN;
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (variance(a) / na, variance(b) / nb);
    let diff = mean(a) - mean(b);
    if va + vb == 0.0 {
        return degenerate(diff == 0.0);
    }
    let t = diff / (va + vb).sqrt();
    let df = (va + vb).powi(2) / (va.powi(2) / (na - 1.0) + vb.powi(2) / (nb - 1.0));
    let dist = StudentsT::new(0.0, 1.0, df).expect("df > 0");
    (2.0 * dist.sf(t.abs())).min(1.0)
}

/// Ranks of the pooled values (average ranks for ties) and the tie term
/// sum(t^3 - t).
fn pooled_ranks(a: &[f64], b: &[f64]) -> (Vec<f64>, f64) {
    let mut all: Vec<(f64, usize)> = a.iter().chain(b).copied().zip(0..).collect();
    all.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut ranks = vec![0.0; all.len()];
    let mut ties = 0.0;
    let mut i = 0;
    while i < all.len() {
        let j = (i..all.len()).find(|&j| all[j].0 != all[i].0).unwrap_or(all.len());
        let rank = (i + j + 1) as f64 / 2.0; // mean of ranks i+1 ..= j
        for item in &all[i..j] {
            ranks[item.1] = rank;
        }
        let t = (j - i) as f64;
        ties += t * t * t - t;
        i = j;
    }
    (ranks, ties)
}

/// Mann-Whitney U, two-sided, normal approximation with tie and continuity
/// corrections; NaN when a side is empty.
pub fn mann_whitney_u_test(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    let (n1, n2) = (a.len() as f64, b.len() as f64);
    let n = n1 + n2;
    let (ranks, ties) = pooled_ranks(a, b);
    let r1: f64 = ranks[..a.len()].iter().sum();
    let u1 = r1 - n1 * (n1 + 1.0) / 2.0;
    let mu = n1 * n2 / 2.0;
    let sigma = (n1 * n2 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)))).sqrt();
    if sigma == 0.0 {
        return 1.0;
    }
    let u = u1.max(n1 * n2 - u1);
    let z = (u - mu - 0.5) / sigma;
    let normal = Normal::new(0.0, 1.0).expect("standard normal");
    (2.0 * normal.sf(z)).min(1.0)
}

/// Brown-Forsythe test of equal variances (Levene's test on absolute
/// deviations from each group's median); NaN with fewer than 2 values a side.
pub fn brown_forsythe_test(groups: &[&[f64]]) -> f64 {
    let k = groups.len() as f64;
    if groups.len() < 2 || groups.iter().any(|g| g.len() < 2) {
        return f64::NAN;
    }
    let z: Vec<Vec<f64>> = groups
        .iter()
        .map(|g| {
            let m = median(g);
            g.iter().map(|x| (x - m).abs()).collect()
        })
        .collect();
    let n: f64 = z.iter().map(|g| g.len() as f64).sum();
    let grand = z.iter().flatten().sum::<f64>() / n;
    let between: f64 = z.iter().map(|g| g.len() as f64 * (mean(g) - grand).powi(2)).sum();
    let within: f64 = z.iter().map(|g| g.iter().map(|x| (x - mean(g)).powi(2)).sum::<f64>()).sum();
    if within == 0.0 {
        return degenerate(between == 0.0);
    }
    let f = (n - k) * between / ((k - 1.0) * within);
    let dist = FisherSnedecor::new(k - 1.0, n - k).expect("positive degrees of freedom");
    dist.sf(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: [f64; 8] = [14.2, 15.1, 16.0, 15.5, 14.9, 17.3, 14.5, 15.8];
    const B: [f64; 7] = [19.1, 20.2, 19.5, 21.0, 19.9, 20.4, 19.0];
    const C: [f64; 10] = [3.0, 3.0, 4.0, 5.0, 5.0, 5.0, 6.0, 7.0, 7.0, 9.0];
    const D: [f64; 11] = [4.0, 5.0, 5.0, 6.0, 6.0, 7.0, 8.0, 8.0, 9.0, 9.0, 10.0];

    fn close(x: f64, reference: f64) {
        assert!((x - reference).abs() <= 1e-9 * reference.abs().max(1e-300) + 1e-12, "{x} vs {reference}");
    }

    // References: scipy 1.14.1, ttest_ind(equal_var=False),
    // mannwhitneyu(alternative="two-sided", method="asymptotic"),
    // levene(center="median").
    #[test]
    fn welch_matches_scipy() {
        close(welch_t_test(&A, &B), 1.9916714650658354e-07);
        close(welch_t_test(&C, &D), 0.07211834547190474);
    }

    #[test]
    fn mann_whitney_matches_scipy_with_ties() {
        close(mann_whitney_u_test(&A, &B), 0.0014600619162422478);
        close(mann_whitney_u_test(&C, &D), 0.08734585123175154);
        close(mann_whitney_u_test(&D, &C), 0.08734585123175154);
    }

    #[test]
    fn brown_forsythe_matches_scipy() {
        close(brown_forsythe_test(&[&A, &B]), 0.5384548499701212);
        close(brown_forsythe_test(&[&C, &D]), 0.6281742782860651);
    }

    #[test]
    fn degenerate_samples() {
        assert_eq!(welch_t_test(&[1.0, 1.0], &[1.0, 1.0]), 1.0);
        assert_eq!(welch_t_test(&[1.0, 1.0], &[2.0, 2.0]), 0.0);
        assert_eq!(mann_whitney_u_test(&[1.0, 1.0], &[1.0, 1.0]), 1.0);
        assert_eq!(brown_forsythe_test(&[&[1.0, 1.0], &[2.0, 2.0]]), 1.0);
        assert!(welch_t_test(&[1.0], &[1.0, 2.0]).is_nan());
    }

    #[test]
    fn summary() {
        let s = Summary::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!((s.n, s.mean, s.min, s.max), (4, 2.5, 1.0, 4.0));
        close(s.sd, (5.0f64 / 3.0).sqrt());
    }
}
