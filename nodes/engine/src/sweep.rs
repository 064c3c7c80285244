//! A sweep: the experiment at every point of a grid of configuration values
//! and for every seed, split into units (one point, one seed) that run in
//! any order, on any machine, and summarize the same: the thesis's claims
//! and each algorithm's means with their confidence intervals at each point.
//!
//! No I/O here: the command line (the `perpetua` crate) reads and writes the
//! unit files; this module says what the units are, turns a unit's episodes
//! into rows, and summarizes rows.

use std::fmt::Write as _;

use perpetua_agent::Algorithm;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::config::{Config, ConfigError};
use crate::experiment::{claims_of, compare_values, Claim, Comparison, COMPARED_METRICS};
pub use crate::metrics::FINAL_WINDOW_S;
use crate::metrics::{pop_rate, EpisodeResult};
use crate::stats::Summary;

/// One swept key and the values it takes, as TOML values (the text after
/// `key=` in `--set`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepAxis {
    /// Dotted configuration key, e.g. `world.acceptance_radius`.
    pub key: String,
    /// Its values, in the order given.
    pub values: Vec<String>,
}

impl SweepAxis {
    /// Parses `key=v1,v2,...` or `key=start:stop:step` (inclusive, numbers).
    /// Commas inside brackets, braces or quotes belong to the value, so
    /// `world.grid.size=[2,2,2],[3,3,3]` has two values.
    pub fn parse(arg: &str) -> Result<Self, ConfigError> {
        let (key, raw) = arg.split_once('=').ok_or_else(|| {
            ConfigError::new(
                "",
                format!(
                    "--set '{arg}' is not of the form key=v1,v2,... or key=start:stop:step \
                     (e.g. world.acceptance_radius=0.8:1.0:0.02)"
                ),
            )
        })?;
        let key = key.trim().to_owned();
        let values = split_top_level(raw);
        if values.iter().any(|v| v.is_empty()) {
            return Err(ConfigError::new(key, format!("empty value in '{raw}'")));
        }
        let values = match values.as_slice() {
            [one] if is_range(one) => range_values(&key, one)?,
            _ => values,
        };
        let mut seen = std::collections::HashSet::new();
        if let Some(dup) = values.iter().find(|v| !seen.insert(v.as_str())) {
            return Err(ConfigError::new(key, format!("value {dup} is given twice")));
        }
        Ok(Self { key, values })
    }
}

fn split_top_level(raw: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for ch in raw.chars() {
        match (quote, ch) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(ch),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(cur.trim().to_owned());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur.trim().to_owned());
    out
}

fn is_range(v: &str) -> bool {
    let parts: Vec<&str> = v.split(':').collect();
    parts.len() == 3 && parts.iter().all(|p| p.trim().parse::<f64>().is_ok())
}

/// `start:stop:step`, inclusive of `stop` within a thousandth of a step,
/// printed with the decimals the three numbers are written with.
fn range_values(key: &str, v: &str) -> Result<Vec<String>, ConfigError> {
    let parts: Vec<&str> = v.split(':').map(str::trim).collect();
    let [start, stop, step] = [0, 1, 2].map(|i| parts[i].parse::<f64>().expect("checked by is_range"));
    let bad = |why: &str| {
        ConfigError::new(key, format!("range '{v}': {why}; write start:stop:step, e.g. 0.8:1.0:0.02"))
    };
    if !(start.is_finite() && stop.is_finite() && step.is_finite()) || step <= 0.0 {
        return Err(bad("the step must be a positive number"));
    }
    if stop < start {
        return Err(bad("stop is below start"));
    }
    let count = ((stop - start) / step + 1e-3).floor() as usize + 1;
    if count > 10_000 {
        return Err(bad("more than 10,000 values"));
    }
    let decimals = parts.iter().map(|p| p.split_once('.').map_or(0, |(_, d)| d.len())).max().unwrap_or(0);
    Ok((0..count).map(|i| format!("{:.*}", decimals, start + i as f64 * step)).collect())
}

/// The whole sweep: the grid, the seeds, the algorithms and the overrides
/// every point shares. Two runs (or shards) belong to one sweep exactly
/// when their plans are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPlan {
    /// The swept keys; the first varies slowest.
    pub axes: Vec<SweepAxis>,
    /// The experiment seeds.
    pub seeds: Vec<u64>,
    /// The algorithms each point runs.
    pub algorithms: Vec<Algorithm>,
    /// `key=value` overrides every point gets (before its own values).
    pub fixed: Vec<String>,
    /// The world file the points start from, if any (as given).
    pub world_file: Option<String>,
}

/// One unit of work: a point of the grid with one seed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepUnit {
    /// Position in the plan's unit order (points, then seeds).
    pub index: usize,
    /// The point's position in the grid order.
    pub point: usize,
    /// The point's value of each axis.
    pub values: Vec<String>,
    /// The seed.
    pub seed: u64,
}

impl SweepUnit {
    /// A file name for the unit's rows, unique in its sweep.
    pub fn file_name(&self) -> String {
        format!("point{:04}_seed{}.csv", self.point, self.seed)
    }
}

impl SweepPlan {
    /// The grid's points, each a value per axis, the first axis slowest.
    pub fn points(&self) -> Vec<Vec<String>> {
        self.axes.iter().fold(vec![Vec::new()], |acc, axis| {
            acc.iter()
                .flat_map(|p| {
                    axis.values.iter().map(move |v| {
                        let mut q = p.clone();
                        q.push(v.clone());
                        q
                    })
                })
                .collect()
        })
    }

    /// Every unit, in order: each point with each seed.
    pub fn units(&self) -> Vec<SweepUnit> {
        self.points()
            .into_iter()
            .enumerate()
            .flat_map(|(point, values)| self.seeds.iter().map(move |&seed| (point, values.clone(), seed)))
            .enumerate()
            .map(|(index, (point, values, seed))| SweepUnit { index, point, values, seed })
            .collect()
    }

    /// The overrides of a unit: the shared ones, the point's values, the
    /// seed and the algorithms.
    pub fn overrides(&self, unit: &SweepUnit) -> Vec<String> {
        let mut sets = self.fixed.clone();
        sets.extend(self.axes.iter().zip(&unit.values).map(|(a, v)| format!("{}={v}", a.key)));
        sets.push(format!("seed={}", unit.seed));
        let names: Vec<String> = self.algorithms.iter().map(|a| format!("\"{}\"", a.name())).collect();
        sets.push(format!("experiment.algorithms=[{}]", names.join(", ")));
        sets
    }

    /// The configuration of a unit (`load` is `Config::load` with the
    /// plan's world file), or what is wrong with its point.
    pub fn config(
        &self,
        unit: &SweepUnit,
        load: impl Fn(&[String]) -> Result<Config, ConfigError>,
    ) -> Result<Config, ConfigError> {
        load(&self.overrides(unit)).map_err(|e| {
            let point: Vec<String> =
                self.axes.iter().zip(&unit.values).map(|(a, v)| format!("{}={v}", a.key)).collect();
            ConfigError::new(e.key, format!("{} (at sweep point {})", e.problem, point.join(", ")))
        })
    }

    /// The CSV header of a unit's rows.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = self.axes.iter().map(|a| a.key.clone()).collect();
        h.extend(ROW_COLUMNS.iter().map(|c| (*c).to_owned()));
        h
    }
}

/// Shard `i` of `n` (1-based) of a sweep: the units whose index is
/// `i - 1` modulo `n`, so every shard gets a share of every part of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 1 to `count`.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl Shard {
    /// The whole sweep as one shard.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `i/n` with 1 <= i <= n.
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || {
            format!("--shard '{s}' must be i/n with 1 <= i <= n, e.g. 2/8 (SLURM: $SLURM_ARRAY_TASK_ID/8)")
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (i.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        if index == 0 || count == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// Whether `unit` is this shard's.
    pub fn owns(&self, unit: &SweepUnit) -> bool {
        unit.index % self.count == self.index - 1
    }
}

/// The columns of a row after the swept keys.
pub const ROW_COLUMNS: [&str; 12] = [
    "seed",
    "algorithm",
    "episode",
    "starts",
    "cumulative_reward_sum",
    "pops_sum",
    "states_visited_mean",
    "collisions",
    "off_target_pops",
    "failed_moves",
    "pops_last_60s",
    "duration_s",
];

/// One episode of a sweep, as its CSV row holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    /// The point's value of each axis.
    pub values: Vec<String>,
    /// The seed.
    pub seed: u64,
    /// The algorithm.
    pub algorithm: Algorithm,
    /// The episode's index among the algorithm's episodes.
    pub episode: usize,
    /// The start way-points, as episodes.csv writes them.
    pub starts: String,
    /// Summed cumulative reward.
    pub cumulative_reward_sum: f64,
    /// Summed pops.
    pub pops_sum: u32,
    /// States visited, mean of the UAVs.
    pub states_visited_mean: f64,
    /// Collision events.
    pub collisions: u64,
    /// Pops from another way-point than the bubble's.
    pub off_target_pops: u64,
    /// Moves that timed out.
    pub failed_moves: u64,
    /// Summed pops in the last 60 s (the whole episode if shorter).
    pub pops_last_60s: u32,
    /// The episode's length, simulated s.
    pub duration_s: f64,
}

impl SweepRow {
    /// The rows of one unit's episodes (in the order run).
    pub fn of_unit(unit: &SweepUnit, episodes: &[EpisodeResult]) -> Vec<SweepRow> {
        crate::episode::numbered(episodes)
            .map(|(episode, e)| {
                let last = e.last();
                SweepRow {
                    values: unit.values.clone(),
                    seed: unit.seed,
                    algorithm: e.spec.algorithm,
                    episode,
                    starts: e.spec.starts_text(),
                    cumulative_reward_sum: e.cumulative_reward_sum(),
                    pops_sum: e.pops_sum(),
                    states_visited_mean: e.states_visited_mean(),
                    collisions: last.collisions,
                    off_target_pops: e.off_target_pops,
                    failed_moves: e.failed_moves,
                    pops_last_60s: e.pops_in_last(FINAL_WINDOW_S),
                    duration_s: last.t,
                }
            })
            .collect()
    }

    /// The row as CSV fields, in [`SweepPlan::header`] order. Numbers are
    /// written in their shortest exact form, so reading a row back gives
    /// the same bits.
    pub fn fields(&self) -> Vec<String> {
        let mut f = self.values.clone();
        f.extend([
            self.seed.to_string(),
            self.algorithm.name().to_owned(),
            self.episode.to_string(),
            self.starts.clone(),
            self.cumulative_reward_sum.to_string(),
            self.pops_sum.to_string(),
            self.states_visited_mean.to_string(),
            self.collisions.to_string(),
            self.off_target_pops.to_string(),
            self.failed_moves.to_string(),
            self.pops_last_60s.to_string(),
            self.duration_s.to_string(),
        ]);
        f
    }

    /// A row from its fields (`axes` swept keys first); `None` with the
    /// reason when a field is missing or malformed.
    pub fn from_fields(axes: usize, f: &[&str]) -> Result<Self, String> {
        if f.len() != axes + ROW_COLUMNS.len() {
            return Err(format!("{} fields where {} are expected", f.len(), axes + ROW_COLUMNS.len()));
        }
        let c = &f[axes..];
        let num = |i: usize| -> Result<f64, String> {
            c[i].parse::<f64>().map_err(|_| format!("{} = '{}' is not a number", ROW_COLUMNS[i], c[i]))
        };
        let int = |i: usize| -> Result<u64, String> {
            c[i].parse::<u64>().map_err(|_| format!("{} = '{}' is not a count", ROW_COLUMNS[i], c[i]))
        };
        Ok(SweepRow {
            values: f[..axes].iter().map(|s| (*s).to_owned()).collect(),
            seed: int(0)?,
            algorithm: Algorithm::from_name(c[1])?,
            episode: int(2)? as usize,
            starts: c[3].to_owned(),
            cumulative_reward_sum: num(4)?,
            pops_sum: int(5)? as u32,
            states_visited_mean: num(6)?,
            collisions: int(7)?,
            off_target_pops: int(8)?,
            failed_moves: int(9)?,
            pops_last_60s: int(10)? as u32,
            duration_s: num(11)?,
        })
    }
}

/// A mean with its two-sided 95% confidence interval (Student's t).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanCi {
    /// Values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

impl MeanCi {
    /// The mean of `xs` and its 95% interval (NaN ends below two values).
    pub fn of(xs: &[f64]) -> Self {
        let s = Summary::of(xs);
        let half = if s.n >= 2 {
            let t = StudentsT::new(0.0, 1.0, (s.n - 1) as f64)
                .expect("n - 1 degrees of freedom")
                .inverse_cdf(0.975);
            t * s.sd / (s.n as f64).sqrt()
        } else {
            f64::NAN
        };
        Self { n: s.n, mean: s.mean, low: s.mean - half, high: s.mean + half }
    }
}

/// One algorithm at one point, over all its seeds' episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointAlgorithm {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Summed cumulative reward.
    pub cumulative_reward_sum: MeanCi,
    /// Summed pops.
    pub pops_sum: MeanCi,
    /// States visited, mean of the UAVs.
    pub states_visited_mean: MeanCi,
    /// Pops per second in the last 60 s.
    pub final_pop_rate: MeanCi,
}

/// A claim at one point, with its effect size.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointClaim {
    /// The claim and its test.
    pub claim: Claim,
    /// Cohen's d of q_htn against q (pooled sd) for "collects more" and
    /// "explores fewer states"; the ratio of the standard deviations
    /// (q_htn / q) for "varies less".
    pub effect: f64,
    /// In how many of the point's seeds the claim holds on that seed's
    /// episodes alone (the thesis's experiment, once per seed).
    pub seeds_holding: usize,
}

/// Everything a sweep says about one point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointSummary {
    /// The point's value of each axis.
    pub values: Vec<String>,
    /// Seeds summarized.
    pub seeds: usize,
    /// Per algorithm, in the plan's order.
    pub algorithms: Vec<PointAlgorithm>,
    /// The thesis's claims (when q and q_htn both ran).
    pub claims: Vec<PointClaim>,
    /// The point's limit ([`crate::limit`]), pops/s, when computed.
    pub limit_pops_per_s: Option<f64>,
}

fn cohen_d(c: &Comparison, na: usize, nb: usize) -> f64 {
    let pooled =
        (((na - 1) as f64 * c.sd_a.powi(2) + (nb - 1) as f64 * c.sd_b.powi(2)) / (na + nb - 2) as f64).sqrt();
    (c.mean_a - c.mean_b) / pooled
}

fn metric(r: &SweepRow, name: &str) -> f64 {
    match name {
        "cumulative_reward_sum" => r.cumulative_reward_sum,
        "pops_sum" => f64::from(r.pops_sum),
        "states_visited_mean" => r.states_visited_mean,
        other => unreachable!("unknown metric {other}"),
    }
}

impl PointSummary {
    /// Summarizes one point's rows (every seed's episodes).
    pub fn of(plan: &SweepPlan, values: &[String], rows: &[&SweepRow]) -> Self {
        let of = |a: Algorithm, f: &dyn Fn(&SweepRow) -> f64| -> Vec<f64> {
            rows.iter().filter(|r| r.algorithm == a).map(|r| f(r)).collect()
        };
        let algorithms = plan
            .algorithms
            .iter()
            .map(|&a| PointAlgorithm {
                algorithm: a,
                cumulative_reward_sum: MeanCi::of(&of(a, &|r| r.cumulative_reward_sum)),
                pops_sum: MeanCi::of(&of(a, &|r| f64::from(r.pops_sum))),
                states_visited_mean: MeanCi::of(&of(a, &|r| r.states_visited_mean)),
                final_pop_rate: MeanCi::of(&of(a, &|r| {
                    pop_rate(r.pops_last_60s, r.duration_s, FINAL_WINDOW_S)
                })),
            })
            .collect();
        let mut seeds: Vec<u64> = rows.iter().map(|r| r.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        let mut claims = Vec::new();
        if plan.algorithms.contains(&Algorithm::Q) && plan.algorithms.contains(&Algorithm::QHtn) {
            let comparison = |m: &'static str, seed: Option<u64>| {
                let of = |a: Algorithm| -> Vec<f64> {
                    rows.iter()
                        .filter(|r| r.algorithm == a && seed.is_none_or(|s| r.seed == s))
                        .map(|r| metric(r, m))
                        .collect()
                };
                let (xs, ys) = (of(Algorithm::QHtn), of(Algorithm::Q));
                (compare_values(Algorithm::QHtn, Algorithm::Q, m, &xs, &ys), xs.len(), ys.len())
            };
            let claims_at = |seed| {
                let (reward, na, nb) = comparison(COMPARED_METRICS[0], seed);
                let (states, _, _) = comparison(COMPARED_METRICS[2], seed);
                (claims_of(&reward, &states), reward, states, na, nb)
            };
            let per_seed: Vec<Vec<Claim>> = seeds.iter().map(|&s| claims_at(Some(s)).0).collect();
            let (pooled, reward, states, na, nb) = claims_at(None);
            for (k, claim) in pooled.into_iter().enumerate() {
                let effect = match (claim.metric, claim.test) {
                    (_, "brown_forsythe") => reward.sd_a / reward.sd_b,
                    ("states_visited_mean", _) => cohen_d(&states, na, nb),
                    _ => cohen_d(&reward, na, nb),
                };
                let seeds_holding = per_seed.iter().filter(|c| c[k].holds).count();
                claims.push(PointClaim { claim, effect, seeds_holding });
            }
        }
        let seeds = seeds.len();
        Self { values: values.to_vec(), seeds, algorithms, claims, limit_pops_per_s: None }
    }
}

/// Every point's summary, in grid order, from all the sweep's rows.
pub fn summarize_points(plan: &SweepPlan, rows: &[SweepRow]) -> Vec<PointSummary> {
    plan.points()
        .iter()
        .map(|values| {
            let at: Vec<&SweepRow> = rows.iter().filter(|r| &r.values == values).collect();
            PointSummary::of(plan, values, &at)
        })
        .collect()
}

/// points.csv: a row per point and algorithm (means and intervals), the
/// claims' p-values, verdicts, effect sizes and the seeds they hold in
/// repeated on each.
pub fn points_csv(plan: &SweepPlan, points: &[PointSummary]) -> String {
    let mut s: String = plan.axes.iter().map(|a| format!("{},", a.key)).collect();
    s.push_str("seeds,algorithm,episodes");
    for m in ["cumulative_reward_sum", "pops_sum", "states_visited_mean", "final_pop_rate"] {
        let _ = write!(s, ",{m}_mean,{m}_ci_low,{m}_ci_high");
    }
    s.push_str(",limit_pops_per_s,final_pop_rate_share_of_limit");
    for c in ["collects_more", "fewer_states", "varies_less"] {
        let _ = write!(s, ",{c}_p,{c}_holds,{c}_effect,{c}_seeds_holding");
    }
    s.push('\n');
    for p in points {
        for a in &p.algorithms {
            for v in &p.values {
                let _ = write!(s, "{},", csv_field(v));
            }
            let _ = write!(s, "{},{},{}", p.seeds, a.algorithm, a.cumulative_reward_sum.n);
            for m in [&a.cumulative_reward_sum, &a.pops_sum, &a.states_visited_mean, &a.final_pop_rate] {
                let _ = write!(s, ",{},{},{}", m.mean, m.low, m.high);
            }
            match p.limit_pops_per_s {
                Some(l) => {
                    let _ = write!(s, ",{l},{}", a.final_pop_rate.mean / l);
                }
                None => s.push_str(",,"),
            }
            if p.claims.is_empty() {
                s.push_str(&",".repeat(12));
            }
            for c in &p.claims {
                let _ = write!(s, ",{},{},{},{}", c.claim.p, c.claim.holds, c.effect, c.seeds_holding);
            }
            s.push('\n');
        }
    }
    s
}

/// A CSV field, quoted when it holds a comma or a quote.
pub fn csv_field(v: &str) -> String {
    if v.contains([',', '"', '\n']) {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_owned()
    }
}

#[cfg(test)]
mod tests;
